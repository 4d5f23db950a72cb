#!/usr/bin/env bash
# Golden HIL test: replays rocket-short/samples.log through gyrolessd and diffs the decoded
# output with rocket-short/samples.log.chk (diff_rates.py states the tolerances).
#   check.sh offline HIL DAEMON WORK   gyrolessd --replay (no bus)
#   check.sh live    HIL DAEMON WORK   gyroless-hil run: the live daemon on vcan (with-vcan)
# WORK must not be under /tmp (the QEMU guest has its own /tmp). Exit 77 = skipped (no live
# mode in this gyrolessd).
set -euo pipefail
mode=$1 hil=$2 daemon=$3 work=$4
here=$(cd "$(dirname "$0")" && pwd)
golden=$here/rocket-short
rm -rf "$work" && mkdir -p "$work" && cd "$work"
case "$mode" in
  offline)
    "$daemon" --log-level warn --config "$golden/config.toml" --replay "$golden/samples.log" \
        --output out.log
    "$hil" decode out.log > got.csv
    /usr/bin/python3 "$here/diff_rates.py" got.csv "$golden/samples.log.chk" ;;
  live)
    if "$daemon" --help | grep -q "Live mode (SocketCAN) is not available"; then
      echo "SKIP: this gyrolessd has no live mode yet"; exit 77
    fi
    rc=0
    "$hil" -q run --sim "$golden" --out run --gyrolessd "$daemon" --no-plots || rc=$?
    [ -f run/capture.log ] || { echo "FAIL: no capture (run exit $rc)"; exit 1; }
    "$hil" decode run/capture.log > got.csv
    # Live: the daemon fuses an instant with one cluster fewer when a frame is later than [can]
    # deadline_s; in the QEMU guest (14-30x slower) that happened on up to 3 % of the rows.
    /usr/bin/python3 "$here/diff_rates.py" got.csv "$golden/samples.log.chk" \
        --max-cluster-diff 0.05
    [ "$rc" = 0 ] || { echo "FAIL: gyroless-hil run exit $rc (run/checks.txt)"; cat run/checks.txt; exit 1; } ;;
  *) echo "usage: check.sh offline|live HIL DAEMON WORK" >&2; exit 2 ;;
esac
