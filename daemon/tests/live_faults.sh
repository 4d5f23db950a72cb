#!/usr/bin/env bash
# CTest daemon_live_faults (label hil): gyrolessd live on vcan0 (hil/vm/with-vcan) through
#   downup   vcan0 goes down mid-stream and comes back: the daemon says so, reopens its
#            sockets without a restart and estimates the rest of the flight accurately
#   silent   cluster 2 stops sending for 40 instants: estimates continue from cluster 1,
#            flagged degraded; cluster 2 is marked stale, then used again when it returns
# Usage: live_faults.sh GYROLESS_HIL GYROLESSD CAPTURE_CHECK WORK_DIR
source "$(dirname "$0")/live_common.sh"

simulate sim 0.1
with_can sim/config.toml normal.toml "stale_timeout_s = 5.0" "deadline_s = 0.02"
with_can sim/config.toml silent.toml "stale_timeout_s = 0.05" "deadline_s = 0.004"
stretch sim/samples.log all.log 4
head -n 200 all.log > first.log    # instants 0..99
tail -n +201 all.log > second.log  # instants 100..199
# Cluster 2 (03200002) silent for instants 60..99: lines 121..200.
awk 'NR >= 121 && NR <= 200 && $3 ~ /^03200002#/ { next } { print }' all.log > silent.log

cat > guest.sh <<'GUEST'
source ./guest_lib.sh
start_capture downup.capture
start_daemon downup normal.toml
canplayer -I first.log
sleep 0.3
ip link set vcan0 down
sleep 0.6
ip link set vcan0 up
sleep 0.8        # the daemon probes a down interface every 0.25 s
canplayer -I second.log
sleep 0.5
stop_daemon downup
stop_capture

start_capture silent.capture
start_daemon silent silent.toml
canplayer -I silent.log
sleep 0.5
stop_daemon silent
stop_capture
GUEST
DAEMON=$daemon "$src/hil/vm/with-vcan" --timeout 600 --env DAEMON -- bash guest.sh

for run in downup silent; do
  [ "$(cat $run.rc)" = 0 ] || { cat $run.txt; fail "$run: gyrolessd exited with $(cat $run.rc)"; }
done
n=$(grep -c "" sim/truth.csv); n=$((n - 1))
expect_log downup.txt "vcan0: interface went down" "downup: the outage is reported"
expect_log downup.txt "vcan0: interface is back, input socket reopened" "downup: input reopened"
expect_log downup.txt "vcan0: interface is back, output socket reopened" "downup: output reopened"
expect_log downup.txt "rejected 0 \[none\]" "downup: no frame rejected after the reopen"
"$check" --capture downup.capture.log --truth sim/truth.csv --min-estimates $((n - 2)) \
    --max-degraded 1 --expect-stopping || fail "interface down/up"
expect_log silent.txt "cluster 2: stale" "silent: cluster 2 marked stale"
expect_log silent.txt "cluster 2: samples again" "silent: cluster 2 back"
expect_log silent.txt ", 40 missing," "silent: the 40 lost samples are counted"
# Instants 60..99 (t 0.030..0.0495 s) from cluster 1 alone; from instant 102 on, both again
# (cluster 2's first frame back comes after cluster 1's, which completes that set while
# cluster 2 is still stale). Elsewhere a few sets may be degraded when the QEMU guest stalls
# the player for longer than the timeouts; that is what the slack in --max-degraded is for.
"$check" --capture silent.capture.log --truth sim/truth.csv --min-estimates "$n" \
    --expect-fused 0.030:0.0499:1 --expect-fused 0.0509:1.0:2 \
    --min-degraded 40 --max-degraded 46 --expect-stopping || fail "silent cluster"
echo "ok: live faults on vcan0 (interface down/up, silent cluster)"
