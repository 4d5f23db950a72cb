#!/usr/bin/env bash
# Fault scenarios end to end: gyroless-hil simulate --fault KIND, then gyroless-hil run, which
# checks each scenario's expect.toml (docs/hil.md, "Fault scenarios").
#   faults.sh offline HIL DAEMON WORK   every scenario through gyrolessd --replay (no bus)
#   faults.sh live    HIL DAEMON WORK   every scenario through the live daemon on vcan0, all in
#                                       ONE with-vcan boot (a QEMU boot costs 30-60 s here), plus
#                                       the golden HIL case (tests/hil_golden/check.sh live)
# Both modes run four of the scenarios once more with the motion-model filter on (--filter
# forward): the checks must hold for the filtered output too.
# WORK must not be under /tmp.
set -euo pipefail
mode=$1 hil=$2 daemon=$3 work=$4
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
# Bus and frame faults with 2 clusters; sensor faults (FDIR isolates the sensor) with 2 and
# with 1 cluster ("-1c"), each on the sensor of the acceptance cases (docs/estimators.md):
# V1 stuck, F2 biased 2 g on y, V3 20x noisier, F0 dead, F1 1.3x too sensitive; like those,
# with white noise (50 mg) and the ADC's quantisation as the only other errors, so that the
# expected accuracy is the Cramer-Rao bound without the sensor (expect.toml's notes).
scenarios=(none stuck saturated silent corrupt repeat reorder burst link-down bias noisy dead scale
           stuck-1c bias-1c noisy-1c dead-1c scale-1c)
forward=(none silent link-down dead-1c)
rm -rf "$work" && mkdir -p "$work" && cd "$work"
for f in "${scenarios[@]}"; do
  kind=${f%-1c}
  clusters=2
  window=()
  errors=paper
  [ "$kind" != "$f" ] && clusters=1
  # link-down: 20 ms, so that the counter advance stays within max_counter_gap (100), in a
  # 0.5 s flight, so that 0.38 s follow the interface coming back.
  [ "$f" = link-down ] && window=(--fault-start 0.1 --fault-end 0.12 --duration 0.5)
  # Sensor faults from 0.05 s to the end of the flight.
  case "$kind" in
    stuck|bias|noisy|dead|scale) errors=noise,quantization ;;
  esac
  case "$kind" in
    stuck) window=(--fault-start 0.05 --fault-sensor 4) ;;
    bias)  window=(--fault-start 0.05 --fault-end 0.25 --fault-sensor 2 --fault-axis 1) ;;
    noisy) window=(--fault-start 0.05 --fault-end 0.25 --fault-sensor 6) ;;
    dead)  window=(--fault-start 0.05 --fault-end 0.25 --fault-sensor 0) ;;
    scale) window=(--fault-start 0.05 --fault-end 0.25 --fault-sensor 1) ;;
  esac
  "$hil" -q simulate --scenario rocket --clusters "$clusters" --adc-bits 16 \
      --sensitivity-v-per-g 0.0125 --errors "$errors" --fault "$kind" "${window[@]}" --out "sim-$f"
done
script=$work/all.sh
# emit_run SCENARIO [--filter forward]: the lines of all.sh that run one scenario and report it
# (RUN dir run-SCENARIO, or run-SCENARIO-forward with the filter on).
emit_run() {
  local f=$1 filter=("${@:2}") out=run-$1 tag=$1 speed=1
  [ ${#filter[@]} -gt 0 ] && out=run-$f-forward tag="$f (forward)"
  # link-down at a tenth of real time: the daemon probes a down interface every 0.25 s, and
  # the 100 ms of log time allowed for its recovery are then 1 s as played, four probes and
  # twenty times the guest's stalls (at 1x a stall could make it miss them).
  [ "$f" = link-down ] && speed=0.1
  if [ "$mode" = offline ]; then
    echo "'$hil' -q run --offline ${filter[*]} --sim sim-$f --out $out --gyrolessd '$daemon' --no-plots > $out.txt 2>&1 || { echo \"FAIL: $tag\"; cat $out.txt; fail=1; }"
  else
    # No set may be fused by the guest's timing: deadline and stale timeout far above its
    # stalls (tens of ms); the scenarios' own losses do the rest.
    echo "'$hil' -q run --no-vm ${filter[*]} --speed $speed --deadline 2 --stale-timeout 5 --sim sim-$f --out $out --gyrolessd '$daemon' --no-plots > $out.txt 2>&1 || { echo \"FAIL: $tag\"; cat $out.txt; fail=1; }"
  fi
  echo "echo \"== $tag: \$(tail -1 $out.txt)\""
}
{
  echo 'set -u; fail=0'
  for f in "${scenarios[@]}"; do emit_run "$f"; done
  # The same checks with the motion-model filter on ([filter] mode = "forward", issue #10):
  # a flight, a stale cluster, a gap with the interface down (the filter restarts after it) and
  # an isolated sensor. The report shows the per-sample estimates beside the filtered ones.
  for f in "${forward[@]}"; do emit_run "$f" --filter forward; done
  if [ "$mode" = live ]; then
    echo "'$repo/tests/hil_golden/check.sh' live '$hil' '$daemon' '$work/golden' || fail=1"
  fi
  echo 'exit $fail'
} > "$script"
if [ "$mode" = offline ]; then
  bash "$script"
else
  # A hang guard, not a verdict on speed: the 22 runs did not end within 600 s in a guest on a
  # host running two busy loops, the whole hil label and a build; the 19 runs before the
  # filter's took 93 s on a quiet host.
  "$repo/hil/vm/with-vcan" --timeout 1500 -- bash "$script"
fi
