#!/usr/bin/env bash
# CTest daemon_live_flight (label hil): gyrolessd live on vcan0 (hil/vm/with-vcan), frames of a
# simulated rocket flight played by canplayer, output captured by candump and decoded.
#   normal     every estimate within 3 sigma of the truth (95 %), equal to gyrolessd --replay
#              of the same log, no degraded estimate, clean SIGTERM with a "stopping" health frame
#   mixed      corrupted (bad CRC), repeated and foreign frames and 1000 bus-off error frames
#              mixed into the stream: each rejected / counted, every good frame still used, the
#              error frames logged in a few lines, not 1000
#   decimated  [can] output_every = 4: one averaged output per 4 estimates, still accurate
#   forward    [filter] mode = "forward" on calibrated sensors (white errors only, where the
#              filter's sigma holds): every estimate within 3 sigma (95 %), equal to
#              gyrolessd --replay with the same configuration, no degraded estimate, the
#              filter's activity logged with the counters and no warning that its model does
#              not explain the flight
# Usage: live_flight.sh GYROLESS_HIL GYROLESSD CAPTURE_CHECK WORK_DIR
source "$(dirname "$0")/live_common.sh"

simulate sim 0.1
# No set may miss its deadline by the guest's timing: `relaxed` (live_common.sh).
with_can sim/config.toml normal.toml "${relaxed[@]}"
with_can normal.toml decimated.toml "output_every = 4"
stretch sim/samples.log normal.log 4
"$daemon" --log-level warn --config normal.toml --replay sim/samples.log --output reference.log
# forward: the same flight on calibrated sensors, the filter on.
"$hil" -q simulate --scenario rocket --clusters 2 --duration 0.1 --adc-bits 16 \
    --sensitivity-v-per-g 0.0125 --errors noise,quantization --out simc
sed -i 's/^interface = .*/interface = "vcan0"/' simc/config.toml
with_can simc/config.toml forward.toml "${relaxed[@]}"
printf '\n[filter]\nmode = "forward"\n' >> forward.toml
stretch simc/samples.log forward.log 4
"$daemon" --log-level warn --config forward.toml --replay simc/samples.log --output reference-forward.log

# mixed: after instant 40, a copy of cluster 1's frame with one data byte flipped (bad CRC);
# after instant 60 the same frame again (counter repeat); a foreign standard frame; 1000
# bus-off error frames. The corrupted frame replaces the good one, so instant 41 lacks cluster
# 1 (fused from cluster 2 when instant 42 supersedes it).
awk '
  NR == 83 { c = (substr($3, 20, 1) == "0") ? "1" : "0"; print $1, $2, substr($3, 1, 19) c substr($3, 21); next }
  { print }
  NR == 121 { print; print $1, $2, "123#DEADBEEF"; for (i = 0; i < 1000; ++i) print $1, $2, "20000040#0000000000000000" }
' sim/samples.log > mixed.raw
stretch mixed.raw mixed.log 4

cat > guest.sh <<'GUEST'
source ./guest_lib.sh
for run in normal mixed decimated forward; do
  cfg=$run.toml; [ "$run" = mixed ] && cfg=normal.toml
  log=$run.log; [ "$run" = decimated ] && log=normal.log
  start_capture "$run.capture"
  start_daemon "$run" "$cfg"
  canplayer -I "$log"
  sleep 0.5
  stop_daemon "$run"
  stop_capture "$run"
done
GUEST
DAEMON=$daemon "$src/hil/vm/with-vcan" --timeout 600 --env DAEMON -- bash guest.sh

for run in normal mixed decimated forward; do
  [ "$(cat $run.rc)" = 0 ] || { cat $run.txt; fail "$run: gyrolessd exited with $(cat $run.rc) after SIGTERM"; }
  expect_log $run.txt "final counters" "$run: final counters logged"
done
n=$(grep -c "" sim/truth.csv); n=$((n - 1))
"$check" --capture normal.capture.log --truth sim/truth.csv --reference reference.log \
    --min-estimates "$n" --max-degraded 0 --expect-stopping --ref-tol 0.01 ||
  fail "normal flight"
expect_log normal.txt "rejected 0 \[none\]" "normal: nothing rejected"
# mixed: 1 bad CRC, 1 counter repeat, the foreign frame is not even received (kernel filter),
# the bus-off is counted; instant 41 is fused from cluster 2 alone at the deadline.
"$check" --capture mixed.capture.log --truth sim/truth.csv \
    --min-estimates "$n" --min-degraded 1 --max-degraded 1 --expect-stopping || fail "mixed frames"
expect_log mixed.txt "rejected frame: bad-crc" "mixed: the corrupted frame is reported"
expect_log mixed.txt "rejected 2 \[bad-crc 1, counter-repeat 1\]" "mixed: rejections counted by kind"
expect_log mixed.txt "bus-off" "mixed: the bus-off error frames are reported"
expect_log mixed.txt "error frames 1000 (bus-off 1000" "mixed: every error frame is counted"
lines=$(grep -c "error frame" mixed.txt || true)
# The first at once, then one line a second (the run lasts a few seconds): never one per frame.
[ "$lines" -le 20 ] || fail "mixed: $lines log lines about error frames for 1000 frames (at most 20)"
"$check" --capture decimated.capture.log --truth sim/truth.csv \
    --min-estimates $((n / 4)) --max-degraded 0 --expect-stopping || fail "decimated output"
m=$(grep -o "published [0-9]*" decimated.txt | tail -1 | cut -d" " -f2)
[ "$m" = $((n / 4)) ] || fail "decimated: published $m outputs for $n estimates, expected $((n / 4))"
"$check" --capture forward.capture.log --truth simc/truth.csv --reference reference-forward.log \
    --min-estimates "$n" --max-degraded 0 --expect-stopping --ref-tol 0.01 ||
  fail "forward filter"
expect_log forward.txt "rejected 0 \[none\]" "forward: nothing rejected"
# With the counters, what the filter did; on calibrated sensors its model explains the flight.
expect_log forward.txt "filter: [0-9]* estimates fused, [0-9]* with the process noise opened" \
    "forward: the filter's activity logged with the counters"
if grep -q "does not explain" forward.txt; then cat forward.txt; fail "forward: the filter warned that its model does not explain a calibrated flight"; fi
echo "ok: live flight on vcan0 (normal, mixed, decimated, forward)"
