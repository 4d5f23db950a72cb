#!/usr/bin/env bash
# CTest daemon_live_buffer (label hil): the receive buffer under the shipped unit's conditions
# and the accounting of every lost frame. gyrolessd runs as an unprivileged user with no
# capability (uid 65534, as DynamicUser= with an empty CapabilityBoundingSet= gives it), and
# is stopped (SIGSTOP) for 1 s while 1 000 frames/s arrive:
#   sysctl   with the package's /usr/lib/sysctl.d/60-gyroless.conf applied, the daemon gets the
#            buffer it asks for (logged, no warning) and loses nothing: every one of the 1 620
#            instants is estimated, 0 rx overflow, 0 missing
#   small    with net.core.rmem_max at 16 KiB the daemon warns that it got less than it asked
#            for, frames are lost, and every loss is counted once: kernel drops (rx overflow)
#            = samples missing (counter gaps) = frames sent - frames received
# Timing: the verdicts hold however fast the guest plays: the 'sysctl' buffer holds about
# 4 000 frames (2 KiB of kernel memory each), 4 s at the played rate, against the 1 s stop and
# the time to drain what queued meanwhile; the 'small' one holds about 16.
# Usage: live_buffer.sh GYROLESS_HIL GYROLESSD CAPTURE_CHECK WORK_DIR
source "$(dirname "$0")/live_common.sh"
command -v setpriv >/dev/null || { echo "SKIP: setpriv (util-linux) not installed"; exit 77; }

simulate sim 0.81                  # 1 620 instants x 2 clusters = 3 240 frames
with_can sim/config.toml buffer.toml "${relaxed[@]}"
stretch sim/samples.log all.log 2    # 1 000 frames/s as played
head -n 3200 all.log > play.log      # 3.2 s: the stall is in here
# The last 20 instants 50 ms apart, after the daemon has caught up: their counters reveal any
# loss at the end of play.log (a loss is only seen when a later frame arrives), and nothing
# can be lost among them unless the daemon stalls for a second.
tail -n +3201 all.log | awk '{ ts = substr($1, 2, length($1) - 2) + (int((NR - 1) / 2) + 1) * 0.05;
  printf "(%017.6f) %s %s\n", ts, $2, $3 }' > tail.log
sent=$(cat play.log tail.log | grep -c "")
cp "$src/systemd/60-gyroless.conf" .

cat > guest.sh <<'GUEST'
source ./guest_lib.sh
default=$(cat /proc/sys/net/core/rmem_max)
for run in sysctl small; do
  if [ "$run" = sysctl ]; then sysctl -q -p 60-gyroless.conf; else sysctl -q -w net.core.rmem_max=16384; fi
  cat /proc/sys/net/core/rmem_max > "$run.rmem_max"
  start_capture "$run.capture"
  # As the unit runs it: another user, no capability (SO_RCVBUFFORCE is refused).
  setpriv --reuid=65534 --regid=65534 --clear-groups --inh-caps=-all --bounding-set=-all \
      "$DAEMON" --config buffer.toml --log-level info > "$run.txt" 2>&1 &
  dpid=$!
  wait_for "$run.txt" "live: " "the daemon's loop"
  canplayer -I play.log & ppid=$!
  sleep 0.3
  kill -STOP $dpid; sleep 1; kill -CONT $dpid
  wait $ppid
  sleep 1
  canplayer -I tail.log
  stop_daemon "$run"
  stop_capture "$run"
done
sysctl -q -w net.core.rmem_max="$default"
GUEST
DAEMON=$daemon "$src/hil/vm/with-vcan" --timeout 600 --env DAEMON -- bash guest.sh

counter() {  # counter RUN PATTERN: the number before PATTERN in the final counters line
  grep "final counters" "$1.txt" | tail -1 | grep -o "[0-9]* $2" | head -1 | cut -d" " -f1
}
for run in sysctl small; do
  [ "$(cat $run.rc)" = 0 ] || { cat $run.txt; fail "$run: gyrolessd exited with $(cat $run.rc)"; }
  expect_log $run.txt "final counters" "$run: final counters logged"
done
n=$(grep -c "" sim/truth.csv); n=$((n - 1))

# sysctl: the buffer asked for, nothing lost.
expect_log sysctl.txt "vcan0: receive buffer 8388608 bytes (\[can\] receive_buffer_bytes = 4194304" \
  "sysctl: the daemon got the 8 MiB it asked for (rmem_max $(cat sysctl.rmem_max))"
if grep -q "less than the" sysctl.txt; then cat sysctl.txt; fail "sysctl: a buffer warning with the drop-in applied"; fi
[ "$(counter sysctl 'missing')" = 0 ] || fail "sysctl: $(counter sysctl missing) samples missing after a 1 s stall"
expect_log sysctl.txt "rx overflow 0;" "sysctl: no frame dropped by the kernel"
"$check" --capture sysctl.capture.log --truth sim/truth.csv --min-estimates "$n" \
    --max-degraded 0 --expect-stopping || fail "sysctl: not every instant estimated"

# small: the warning, losses, and every one of them counted once.
expect_log small.txt "receive buffer [0-9]* bytes, less than the 8388608 asked for" \
  "small: the daemon says it got less than it asked for"
got=$(counter small 'frames (')
lost=$(grep "final counters" small.txt | tail -1 | grep -o "rx overflow [0-9]*" | cut -d" " -f3)
missing=$(counter small 'missing')
echo "small: sent $sent, received $got, kernel drops $lost, samples missing $missing"
[ "$lost" -gt 0 ] || fail "small: no frame was lost: the test did not test the accounting"
[ "$missing" = "$lost" ] || fail "small: $missing samples missing but $lost frames dropped by the kernel"
[ $((got + lost)) = "$sent" ] || fail "small: received $got + dropped $lost != sent $sent"
echo "ok: receive buffer on vcan0 (as the unit runs: 8 MiB with the sysctl, nothing lost in a 1 s stall; every loss counted with 16 KiB)"
