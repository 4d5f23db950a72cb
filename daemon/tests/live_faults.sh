#!/usr/bin/env bash
# CTest daemon_live_faults (label hil): gyrolessd live on vcan0 (hil/vm/with-vcan) through
#   downup   vcan0 goes down mid-stream and comes back: the daemon says so, reopens its
#            sockets without a restart and estimates the rest of the flight accurately
#   silent   cluster 2 stops sending for 400 instants (1.6 s as played): estimates continue
#            from cluster 1, flagged degraded; cluster 2 is marked stale (after a stale timeout
#            of 0.5 s), every lost sample is counted, and it is used again when it returns
# Usage: live_faults.sh GYROLESS_HIL GYROLESSD CAPTURE_CHECK WORK_DIR
source "$(dirname "$0")/live_common.sh"

simulate sim 0.25
with_can sim/config.toml normal.toml "${relaxed[@]}"
# The silence is the test: a stale timeout well inside it (0.5 s of the 1.6 s) and above the
# stalls of a loaded guest (up to 0.2 s seen with two busy loops on the host). A stall longer
# than the timeout would restart the traffic (every cluster waited for again: a stalled daemon
# must not call a cluster stale), so a stale timeout below the stalls could hide the silence.
# The deadline is above the stale timeout, so a silent instant is fused when the next instant
# supersedes it or when cluster 2 is stale, never by a clock race. Played 8x slower (250
# instants/s), which the loaded guest's daemon keeps up with.
with_can sim/config.toml silent.toml "stale_timeout_s = 0.5" "deadline_s = 2.0"
stretch sim/samples.log all.log 4
stretch sim/samples.log slow.log 8
head -n 200 all.log > first.log    # instants 0..99
sed -n '201,400p' all.log > second.log  # instants 100..199
# Cluster 2 (03200002) silent for instants 60..459: lines 121..920.
awk 'NR >= 121 && NR <= 920 && $3 ~ /^03200002#/ { next } { print }' slow.log > silent.log

cat > guest.sh <<'GUEST'
source ./guest_lib.sh
start_capture downup.capture
start_daemon downup normal.toml
canplayer -I first.log
wait_for downup.capture.log " 03300001##[0-9A-F]*" "the first rate-state frames"
sleep 1          # the last frames are processed before the link goes (30x the guest's stalls)
ip link set vcan0 down
wait_for downup.txt "vcan0: interface went down" "the daemon to see the outage"
ip link set vcan0 up
wait_for downup.txt "input socket reopened" "the input socket to be reopened"
wait_for downup.txt "output socket reopened" "the output socket to be reopened"
canplayer -I second.log
sleep 0.5
stop_daemon downup
stop_capture downup

start_capture silent.capture
start_daemon silent silent.toml
canplayer -I silent.log
sleep 0.5
stop_daemon silent
stop_capture silent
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
expect_log downup.txt ", 0 missing," "downup: nothing was sent while the link was down"
# first.log and second.log: instants 0..199, every one of them estimated from both clusters.
"$check" --capture downup.capture.log --truth sim/truth.csv --min-estimates 200 \
    --max-degraded 0 --expect-stopping || fail "interface down/up"
expect_log silent.txt "cluster 2: stale" "silent: cluster 2 marked stale"
expect_log silent.txt "cluster 2: samples again" "silent: cluster 2 back"
expect_log silent.txt ", 400 missing," "silent: the 400 lost samples are counted"
expect_log silent.txt "rejected 0 \[none\]" "silent: the first frame back is accepted (its timestamp confirms the gap)"
# Instants 60..459 (t 0.030..0.2295 s) from cluster 1 alone, and instant 460 too: cluster 2's
# first frame back comes after cluster 1's, which completes that set while cluster 2 is still
# stale. From instant 461 on, both again. Exactly those 401 are degraded: no other set can
# miss anything, whatever the guest's timing.
"$check" --capture silent.capture.log --truth sim/truth.csv --min-estimates "$n" \
    --expect-fused 0.0:0.0299:2 --expect-fused 0.030:0.2301:1 --expect-fused 0.2303:1.0:2 \
    --min-degraded 401 --max-degraded 401 --expect-stopping || fail "silent cluster"
echo "ok: live faults on vcan0 (interface down/up, silent cluster)"
