#!/usr/bin/env bash
# can-utils interop on a real SocketCAN stack: a samples.log written by `gyroless-hil simulate`
# is played onto vcan0 by Debian's canplayer and recorded back with `candump -L`. The recording
# must carry the same frames (the kernel may add the FD flag bit to the flags nibble), and
# gyrolessd must produce byte-identical RATES.csv from the original and from the recording.
#
# Usage: canplayer_roundtrip.sh GYROLESS_HIL GYROLESSD WORK_DIR   (WORK_DIR not under /tmp: the
# QEMU guest mounts its own /tmp)
set -euo pipefail
hil=$1 daemon=$2 work=$3
here=$(cd "$(dirname "$0")" && pwd)
rm -rf "$work" && mkdir -p "$work" && cd "$work"

# The paper's 12.2 mg ADC step with a +-400 g range, so the rocket does not saturate.
"$hil" -q simulate --scenario rocket --clusters 2 --duration 0.05 \
    --adc-bits 16 --sensitivity-v-per-g 0.0125 --out sim

"$here/../vm/with-vcan" --timeout 600 -- bash -c '
  receivers() { cat /proc/net/can/rcvlist_* 2>/dev/null | grep -Ec "^[[:space:]]+vcan0[[:space:]]" || true; }
  before=$(receivers)
  candump -L vcan0 > recorded.log & pid=$!
  # Until candump has bound its socket (an event, not a guess at how slow the guest is).
  for _ in $(seq 1200); do [ "$(receivers)" -gt "$before" ] && break; sleep 0.05; done
  canplayer -I sim/samples.log
  # vcan delivers at send time: every frame is in candump'"'"'s queue; let it write them out.
  n=$(grep -c "" sim/samples.log)
  for _ in $(seq 1200); do [ "$(grep -c "" recorded.log)" -ge "$n" ] && break; sleep 0.05; done
  kill $pid'

frames() { cut -d" " -f2- "$1" | sed "s/##[0-9A-F]/##/"; }
if ! diff <(frames sim/samples.log) <(frames recorded.log) > frames.diff; then
  echo "FAIL: the recorded frames differ from the played ones:"; head -5 frames.diff; exit 1
fi
"$daemon" --log-level warn --config sim/config.toml --replay sim/samples.log --output original.csv
"$daemon" --log-level warn --config sim/config.toml --replay recorded.log --output recorded.csv
if ! cmp original.csv recorded.csv; then
  echo "FAIL: RATES.csv from the recording differs from the original's"; exit 1
fi
echo "ok: $(wc -l < recorded.log) frames through canplayer/candump on vcan0, identical rates"
