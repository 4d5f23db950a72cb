# Shared by the live-mode HIL tests (daemon/tests/live_*.sh): sourced, not run.
#   HIL DAEMON CHECK WORK   the gyroless-hil, gyrolessd and gyrolessd_capture_check binaries and
#                           the work directory (not under /tmp: the QEMU guest has its own).
# Host side: simulate a flight, write configurations, stretch a candump log in time.
# Guest side (guest_lib, written into WORK): start/stop the daemon and candump, play logs.
set -euo pipefail
hil=$1 daemon=$2 check=$3 work=$4
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
src=$(cd "$here/../.." && pwd)
rm -rf "$work" && mkdir -p "$work" && cd "$work"

# simulate NAME DURATION: a rocket flight with 2 clusters (16-bit ADC, +-400 g: no saturation).
simulate() {
  "$hil" -q simulate --scenario rocket --clusters 2 --duration "$2" \
      --adc-bits 16 --sensitivity-v-per-g 0.0125 --out "$1"
  sed -i 's/^interface = .*/interface = "vcan0"/' "$1/config.toml"
}

# stretch IN OUT FACTOR: the same frames, FACTOR times slower (canplayer plays log time;
# QEMU runs code ~14x slower than the host, so the tests play 4x slower than real time: the
# daemon keeps up; a verdict never depends on it doing so in time, see `relaxed` below).
stretch() {
  awk -v f="$3" '{ ts = substr($1, 2, length($1) - 2) * f; printf "(%017.6f) %s %s\n", ts, $2, $3 }' "$1" > "$2"
}

# with_can CONFIG_IN CONFIG_OUT "KEY = VALUE" ...: CONFIG_IN with [can] keys added or replaced.
with_can() {
  local in=$1 out=$2; shift 2
  cp "$in" "$out"
  local kv key
  for kv in "$@"; do
    key=${kv%% =*}
    if grep -q "^$key = " "$out"; then
      sed -i "s|^$key = .*|$kv|" "$out"
    else
      sed -i "s|^\[can\].*|&\n$kv|" "$out"
    fi
  done
}

fail() { echo "FAIL: $*"; exit 1; }
expect_log() {   # expect_log FILE PATTERN WHAT
  grep -q -- "$2" "$1" || { echo "---- $1 ----"; cat "$1"; fail "$3 (no '$2' in $1)"; }
}

# Timing. Nothing in these tests may depend on the QEMU guest's pace (it stalls for 30-40 ms
# at times, and a loaded host makes that worse). Where a test is not about a deadline, the
# daemon's [can] deadline_s and stale_timeout_s are set far above any stall (`relaxed` below),
# so every set is fused complete or by being superseded, never by the clock; waits are for
# events (a log line, a socket bound), bounded, never for a fixed time.
relaxed=("deadline_s = 2.0" "stale_timeout_s = 5.0")

cat > guest_lib.sh <<'GUEST'
# Sourced in the guest by the test's guest script.
set -u
# wait_for FILE PATTERN [WHAT]: until FILE has a line matching PATTERN (bounded: 60 s).
wait_for() {
  for _ in $(seq 1200); do grep -q -- "$2" "$1" 2>/dev/null && return 0; sleep 0.05; done
  echo "timed out waiting for ${3:-$2} in $1"; return 1
}
# receivers: CAN receive filters bound on vcan0 (candump's and the daemon's sockets).
receivers() { cat /proc/net/can/rcvlist_* 2>/dev/null | grep -Ec '^[[:space:]]+vcan0[[:space:]]' || true; }
# start_daemon NAME CONFIG [ARGS...]: gyrolessd in the background, log NAME.txt, pid in dpid;
# waits until it logs that the loop runs (sockets bound).
start_daemon() {
  local name=$1 cfg=$2; shift 2
  "$DAEMON" --config "$cfg" --log-level info "$@" > "$name.txt" 2>&1 &
  dpid=$!
  for _ in $(seq 600); do grep -q "live: " "$name.txt" && return 0; sleep 0.1; done
  echo "daemon $name did not start:"; cat "$name.txt"; return 1
}
# stop_daemon NAME: SIGTERM, wait; its exit status goes into NAME.rc
stop_daemon() {
  local rc=0
  kill -TERM "$dpid"; wait "$dpid" || rc=$?
  echo "$rc" > "$1.rc"
}
# start_capture NAME: candump -L of node 1's rate-state, roll-state and health frames into
# NAME.log; returns once candump's socket is bound (its three filters are registered), not
# after a fixed time.
start_capture() {
  local before; before=$(receivers)
  candump -D -L -r 4194304 vcan0,03300001:1FFFFFFF,03310001:1FFFFFFF,1C480001:1FFFFFFF > "$1.log" &
  cpid=$!
  for _ in $(seq 1200); do [ "$(receivers)" -ge $((before + 3)) ] && return 0; sleep 0.05; done
  echo "candump did not bind its socket"; return 1
}
# wait_published LOG N [WHAT]: until candump's LOG holds N rate-state frames of node 1 (the
# daemon has estimated what was played so far). Bounded (60 s).
wait_published() {
  for _ in $(seq 1200); do
    [ "$(grep -c " 03300001##" "$1" 2>/dev/null)" -ge "$2" ] && return 0
    sleep 0.05
  done
  echo "timed out waiting for $2 rate-state frames (${3:-}) in $1"; return 1
}
# stop_capture NAME: after the daemon NAME has exited, every frame it sent is in candump's
# queue (vcan delivers at send time). Wait until candump has written them all: as many
# rate-state frames as the daemon's final counters say it published, then the last health
# frame (the "stopping" one: the daemon's last frame). Bounded (60 s); then stop candump.
stop_capture() {
  local log="$1.capture.log" published
  published=$(grep "final counters" "$1.txt" 2>/dev/null | tail -1 | grep -o "published [0-9]*" | cut -d" " -f2)
  for _ in $(seq 1200); do
    [ "$(grep -c " 03300001##" "$log" 2>/dev/null)" -ge "${published:-0}" ] &&
      tail -n 1 "$log" 2>/dev/null | grep -q " 1C480001##" && break
    sleep 0.05
  done
  kill -INT "$cpid"; wait "$cpid" 2>/dev/null || true
}
GUEST
