#!/bin/sh
# CTest systemd_analyze_verify (label packaging): `systemd-analyze verify` of an installed
# instance. Installs the build into a temporary root (DESTDIR, prefix /usr, as the .deb does),
# instantiates gyrolessd@test.service with /etc/gyroless/test.toml (the example config), and
# verifies it with --root, which needs no running systemd (this machine has none as PID 1).
# systemd 252's verify exits 0 on unknown keys and unparsable values and only prints them, so
# ANY output counts as a failure; a deliberately broken instance checks that the warnings are
# seen at all. Also verifies the instance with the realtime drop-in and bounds the offline
# `systemd-analyze security` exposure score.
# Usage: analyze_verify.sh CMAKE BUILD_DIR        Exit 77 (skipped) without systemd-analyze.
set -eu
cmake=$1
build=$2
max_exposure=${GYROLESS_MAX_EXPOSURE:-1.5}
command -v systemd-analyze >/dev/null || { echo "systemd-analyze not installed: skipped"; exit 77; }
[ -d /usr/lib/systemd/system ] || { echo "no /usr/lib/systemd/system: skipped"; exit 77; }
tmp=$(mktemp -d "${TMPDIR:-/tmp}/gyroless-verify-XXXXXX")
trap 'rm -rf "$tmp"' EXIT
root=$tmp/root
fail() { echo "analyze_verify: FAIL: $*" >&2; exit 1; }

DESTDIR="$root" "$cmake" --install "$build" --prefix /usr >"$tmp/install.log" 2>&1 ||
  { cat "$tmp/install.log" >&2; fail "cmake --install failed"; }
# What verify resolves inside the root: the standard targets the unit is ordered against and
# that every service implicitly depends on (sysinit.target, ...), and ExecReload's /bin/kill.
# The host's units are copied next to ours (never over it).
for f in /usr/lib/systemd/system/*; do
  [ -e "$root/usr/lib/systemd/system/$(basename "$f")" ] || cp -a "$f" "$root/usr/lib/systemd/system/"
done
[ -e "$root/bin" ] || ln -s usr/bin "$root/bin"
[ -x /bin/kill ] || fail "no /bin/kill on this machine (procps), which ExecReload= names"
cp /bin/kill "$root/usr/bin/kill"
cp "$root/etc/gyroless/example.toml" "$root/etc/gyroless/test.toml"

verify() {  # verify UNIT: prints what systemd-analyze said; status 1 if it said anything
  out=$(cd "$tmp" && systemd-analyze verify --root="$root" "$1" 2>&1) && rc=0 || rc=$?
  [ -z "$out" ] && [ "$rc" -eq 0 ] && return 0
  printf '%s\n(exit %s)\n' "$out" "$rc"
  return 1
}

# The negative control: an instance whose drop-in has an unknown key and a bad value.
mkdir -p "$root/etc/systemd/system/gyrolessd@broken.service.d"
printf '[Service]\nNoSuchSetting=1\nWatchdogSec=banana\n' \
  >"$root/etc/systemd/system/gyrolessd@broken.service.d/broken.conf"
if verify 'gyrolessd@broken.service' >"$tmp/broken.out"; then
  fail "systemd-analyze verify reported nothing for a broken unit: this test would be blind"
fi
grep -q NoSuchSetting "$tmp/broken.out" || { cat "$tmp/broken.out" >&2; fail "control not seen"; }

verify 'gyrolessd@test.service' || fail "systemd-analyze verify gyrolessd@test.service"
echo "analyze_verify: gyrolessd@test.service: verify clean"

mkdir -p "$root/etc/systemd/system/gyrolessd@rt.service.d"
cp "$root/usr/share/doc/gyroless/examples/realtime.conf" "$root/etc/systemd/system/gyrolessd@rt.service.d/"
cp "$root/etc/gyroless/example.toml" "$root/etc/gyroless/rt.toml"
verify 'gyrolessd@rt.service' || fail "systemd-analyze verify gyrolessd@rt.service (realtime.conf)"
echo "analyze_verify: gyrolessd@rt.service with realtime.conf: verify clean"

# The hardening, as systemd scores it (0 = locked down, 10 = exposed).
if ! (cd "$tmp" && systemd-analyze security --offline=yes --root="$root" \
        --threshold="$(echo "$max_exposure" | awk '{printf "%d", $1 * 10}')" \
        'gyrolessd@test.service') >"$tmp/security.out" 2>&1; then
  grep -E '✗|Overall' "$tmp/security.out" >&2 || cat "$tmp/security.out" >&2
  fail "systemd-analyze security: exposure above $max_exposure"
fi
grep 'Overall exposure' "$tmp/security.out" || true
echo "analyze_verify: OK"
