#!/usr/bin/env bash
# Installs the Debian 12 packages gyroless needs, only those that are missing.
# Usage: scripts/deps.sh            (build + test dependencies)
set -euo pipefail

packages=(
  cmake ninja-build g++ pkg-config
  libeigen3-dev libspdlog-dev libfmt-dev libtomlplusplus-dev libcli11-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  # spin-table calibration (calibration/: gyroless-cal)
  libceres-dev
  # DBC and candump interop tests (an independent decoder), CAN tools
  python3-canmatrix python3-can can-utils
  # libFuzzer targets (CI fuzzes the frame decoder and the log parser)
  clang-14 libclang-rt-14-dev
  # the QEMU guest that gives HIL tests a real vcan where the host kernel has none
  qemu-system-x86 busybox-static cpio
  # packaging: systemd-analyze verify of the unit, dpkg-shlibdeps for the .deb's Depends,
  # strace for the check of the unit's system-call filter against the daemon
  systemd dpkg-dev strace
  # the HIL report's plots (gyroless-hil compare / run / study, the main job)
  gnuplot-nox
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0

echo "gyroless: installing missing Debian packages: ${missing[*]}" >&2
sudo=""
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "gyroless: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
  sudo=sudo
fi
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
