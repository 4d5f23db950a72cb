#!/usr/bin/env bash
# CTest systemd_notify_watchdog (label hil): the real gyrolessd in live mode on vcan0, under
# hil/vm/with-vcan, talking sd_notify to notify_watchdog.py as it would to systemd (READY=1
# after the CAN sockets are bound, STATUS=, WATCHDOG=1 every half WATCHDOG_USEC, no pings once
# the loop is stalled with --test-stall-after). See docs/systemd.md.
#
# Usage: notify_watchdog.sh GYROLESSD WORK_DIR   (WORK_DIR not under /tmp: the QEMU guest
# mounts its own /tmp). GYROLESS_NOTIFY_WATCHDOG_USEC, GYROLESS_NOTIFY_STALL_S and
# GYROLESS_NOTIFY_READY_TIMEOUT_S tune the run (notify_watchdog.py) and reach the guest.
set -euo pipefail
daemon=$1 work=$2
here=$(cd "$(dirname "$0")" && pwd)
src=$(cd "$here/../.." && pwd)
rm -rf "$work" && mkdir -p "$work" && cd "$work"

# The shipped example configuration, on the test's interface.
sed 's/^interface = "can0"/interface = "vcan0"/' "$src/systemd/example.toml" > config.toml
grep -q '^interface = "vcan0"' config.toml || { echo "FAIL: cannot retarget example.toml"; exit 1; }

exec "$src/hil/vm/with-vcan" --timeout 600 \
  --env GYROLESS_NOTIFY_WATCHDOG_USEC --env GYROLESS_NOTIFY_STALL_S \
  --env GYROLESS_NOTIFY_READY_TIMEOUT_S \
  -- /usr/bin/python3 "$here/notify_watchdog.py" "$daemon" "$work/config.toml" vcan0
