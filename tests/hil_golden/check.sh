#!/usr/bin/env bash
# Golden HIL test: replays rocket-short/samples.log through gyrolessd and diffs the decoded
# output with rocket-short/samples.log.chk (diff_rates.py states the tolerances).
#   check.sh offline HIL DAEMON WORK   gyrolessd --replay (no bus)
#   check.sh live    HIL DAEMON WORK   gyroless-hil run: the live daemon on vcan (with-vcan)
# WORK must not be under /tmp (the QEMU guest has its own /tmp).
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
    rc=0
    # [can] deadline_s and stale_timeout_s far above the guest's stalls (tens of ms): every
    # instant is fused complete, whatever the guest's timing, so the output must equal the
    # golden one row for row (it used to allow 5 % of rows fused with one cluster fewer).
    "$hil" -q run --sim "$golden" --out run --gyrolessd "$daemon" --no-plots \
        --deadline 2 --stale-timeout 5 || rc=$?
    [ -f run/capture.log ] || { echo "FAIL: no capture (run exit $rc)"; exit 1; }
    "$hil" decode run/capture.log > got.csv
    /usr/bin/python3 "$here/diff_rates.py" got.csv "$golden/samples.log.chk"
    [ "$rc" = 0 ] || { echo "FAIL: gyroless-hil run exit $rc (run/checks.txt)"; cat run/checks.txt; exit 1; } ;;
  *) echo "usage: check.sh offline|live HIL DAEMON WORK" >&2; exit 2 ;;
esac
