#!/usr/bin/env bash
# CTest daemon_live_signals (label hil): gyrolessd live on vcan0 (hil/vm/with-vcan) and signals
#   SIGHUP with a bad file   the daemon keeps running on the old configuration and logs every
#                            diagnostic with file:line
#   SIGHUP with a FIFO as calibration file   refused at once (the loop never blocks on it)
#   SIGHUP with a good file  the new configuration is used (here: a new output_every and
#                            health period, and the tick follows the new period; and the
#                            forward filter turned on: a new filter starts at the first
#                            estimate after the reload, flagged filter-reset, and its
#                            estimates hold 3 of their sigmas; its roll-state frames come
#                            with every filtered estimate and none before, and the roll
#                            angle holds 3 of its sigma of the true one)
#   SIGTERM mid-stream       exit 0 with a last "stopping" health frame, while frames still flow
# Each reload is sent once the daemon has published every estimate of what was played before
# it (counted in the capture), so what each configuration estimated never depends on the
# guest's pace.
# Usage: live_signals.sh GYROLESS_HIL GYROLESSD CAPTURE_CHECK WORK_DIR
source "$(dirname "$0")/live_common.sh"

# Calibrated sensors (white errors only): the filter's sigma holds there (docs/estimators.md).
"$hil" -q simulate --scenario rocket --clusters 2 --duration 0.2 --adc-bits 16 \
    --sensitivity-v-per-g 0.0125 --errors noise,quantization --out sim
sed -i 's/^interface = .*/interface = "vcan0"/' sim/config.toml
with_can sim/config.toml good.toml "${relaxed[@]}"
with_can good.toml good2.toml "output_every = 2" "health_period_s = 0.05"
printf '\n[filter]\nmode = "forward"\n' >> good2.toml
cp good.toml bad.toml
printf '\n[daemon]\nsched_fifo_priority = 120\nstats_period = 1\n' >> bad.toml
bad_line=$(grep -n '^sched_fifo_priority' bad.toml | cut -d: -f1)
# A calibration file that is a FIFO nobody writes: a blocking open would stall the loop.
mkfifo cal.fifo
awk '/^\[\[cluster\]\]/ && !done { print; print "calibration = \"cal.fifo\""; done = 1; next } { print }' \
    good.toml > fifo.toml
stretch sim/samples.log all.log 4
head -n 200 all.log > part1.log               # instants 0..99     t in [0, 0.05) s
sed -n '201,400p' all.log > part2.log         # 100..199           [0.05, 0.1)
sed -n '401,600p' all.log > part3.log         # 200..299, filtered [0.1, 0.15)
tail -n +601 all.log > part4.log              # 300..399, SIGTERM while it plays
cp good.toml live.toml

cat > guest.sh <<'GUEST'
source ./guest_lib.sh
start_capture signals.capture
start_daemon signals live.toml
canplayer -I part1.log
cp bad.toml live.toml; kill -HUP $dpid
wait_for signals.txt "reload failed: 2 configuration" "the bad reload"
cp fifo.toml live.toml; kill -HUP $dpid
wait_for signals.txt "calibration file(s) rejected" "the FIFO reload"
canplayer -I part2.log
wait_published signals.capture.log 200 "parts 1 and 2"
cp good2.toml live.toml; kill -HUP $dpid
wait_for signals.txt "reload: live.toml with" "the good reload"
canplayer -I part3.log
wait_published signals.capture.log 250 "part 3"
canplayer -I part4.log & ppid=$!
sleep 0.15       # SIGTERM while part 4 is being played
stop_daemon signals
wait $ppid || true
stop_capture signals
GUEST
DAEMON=$daemon "$src/hil/vm/with-vcan" --timeout 600 --env DAEMON -- bash guest.sh

[ "$(cat signals.rc)" = 0 ] || { cat signals.txt; fail "SIGTERM mid-stream: exit $(cat signals.rc), expected 0"; }
expect_log signals.txt "live.toml:$bad_line:1: daemon.sched_fifo_priority: must be within \[0, 99\]" \
  "bad reload: the diagnostic names file and line"
expect_log signals.txt "daemon.stats_period: unknown key" "bad reload: every diagnostic is logged"
expect_log signals.txt "reload failed: 2 configuration error(s) in live.toml; keeping the running configuration" \
  "bad reload: the daemon says it keeps running"
expect_log signals.txt "cal.fifo: cannot use as calibration file: it is a FIFO, not a regular file" \
  "FIFO reload: refused with the file named"
expect_log signals.txt "reload failed: 1 calibration file(s) rejected" "FIFO reload: the daemon keeps running"
expect_log signals.txt "reload: live.toml with 2 cluster(s), method gls, filter forward" "good reload: applied"
# The tick follows the new health period (a quarter of 0.05 s): it stayed at 0.1 s before.
expect_log signals.txt "reload: live.toml with 2 cluster(s).*; tick 12.5 ms" "good reload: the tick is re-armed"
expect_log signals.txt "SIGTERM: stopping" "SIGTERM logged"
# Parts 1 and 2 fully (200 estimates, one per instant), part 3 fully (50, averaged by 2 and
# filtered), part 4 partly; every estimate within 3 of its sigmas (95 %), and so is the
# filter's roll angle from its start on (--expect-roll).
"$check" --capture signals.capture.log --truth sim/truth.csv --min-estimates 250 \
    --max-degraded 1 --expect-stopping --expect-roll --rates-out signals.rates.csv || fail "signals"
# The filter: off before the reload (no filter-reset flag, bit 12, before t = 0.1 s); on
# after it, started once, at the first estimate of part 3.
awk -F, 'NR > 1 && int($16 / 4096) % 2 == 1 { print NR - 1, $1 }' signals.rates.csv > resets.txt
first_filtered=$(awk -F, 'NR > 1 && $1 >= 0.1 { print NR - 1; exit }' signals.rates.csv)
[ "$(wc -l < resets.txt)" = 1 ] && [ "$(cut -d" " -f1 resets.txt)" = "$first_filtered" ] || {
  cat resets.txt; fail "good reload: one filter-reset expected, at estimate $first_filtered (t >= 0.1 s)"; }
echo "ok: live signals on vcan0 (bad and good SIGHUP, the filter turned on, SIGTERM mid-stream)"
