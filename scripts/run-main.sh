#!/usr/bin/env bash
# The main job: simulate the paper's spinning rocket, fly it through the real gyrolessd over a
# virtual CAN bus (gyroless-hil run: vcan natively, or in a QEMU guest where the kernel has no
# CAN), and compare the estimated rates with the truth (docs/hil.md).
#
# --offline runs the same chain without a bus: gyrolessd --replay instead of the live daemon.
#
# Safe on a fresh Debian 12: scripts/deps.sh installs the missing packages first.
set -Eeuo pipefail

usage() {
  cat <<'EOF'
Usage: scripts/run-main.sh [options]

Simulates the paper's rocket (nominal launch, 0.25 s, the paper's sensor errors), plays it as
CAN FD sample frames onto vcan0 into the live gyrolessd (gyroless-hil run; in a QEMU guest when
this kernel has no CAN), captures the daemon's output frames, compares the estimated rates with
the truth, and writes a report with plots.

Options:
  --clusters N     clusters in the Figure-2 layout (default 10; the paper used 2/10/100/500)
  --method M       gls (default) | ml | closed-form | fixed-only | merhav
                   (merhav is simulated at 32 kHz: it needs >= 3 samples per vibration period)
  --out DIR        output folder (default out/main in the repository)
  --max-rms LIST   acceptance limits passed to compare, e.g. p=0.5,q=0.1 (exit 1 if exceeded)
  --sweep LIST     also run these cluster counts (e.g. 2,10,100,500) offline and print an RMS table
  --offline        no bus: gyrolessd --replay of the same frames instead of the live daemon
  --speed F        replay speed factor for the bus run (default: 1 = real time on a native
                   vcan, 0.2 in the QEMU guest, which is 14-30x slower than the host)
  -h, --help       this text

Writes DIR/sim/ (samples.log, truth.csv, config.toml, expect.toml), DIR/run/ (report.md,
summary.json, plots/*.png, capture.log, daemon.log, checks.txt, replay.json) and, for the
offline replay of samples.csv, DIR/rates.csv. Exits non-zero if any step fails (1 = a scenario
check or a --max-rms limit failed). JOBS=N sets the build parallelism (default: nproc).
EOF
}

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build="$repo/build/main"
clusters=10
method=gls
out="$repo/out/main"
max_rms=""
sweep=""
offline=0
speed=auto
step="parsing the command line"

die() {
  echo "run-main: $*" >&2
  exit 64
}

parse_args() {
  while [ $# -gt 0 ]; do
    case "$1" in
      --clusters) [ $# -ge 2 ] || die "--clusters needs a value"; clusters=$2; shift 2 ;;
      --method) [ $# -ge 2 ] || die "--method needs a value"; method=$2; shift 2 ;;
      --out) [ $# -ge 2 ] || die "--out needs a value"; out=$2; shift 2 ;;
      --max-rms) [ $# -ge 2 ] || die "--max-rms needs a value"; max_rms=$2; shift 2 ;;
      --sweep) [ $# -ge 2 ] || die "--sweep needs a value"; sweep=$2; shift 2 ;;
      --offline) offline=1; shift ;;
      --speed) [ $# -ge 2 ] || die "--speed needs a value"; speed=$2; shift 2 ;;
      -h | --help) usage; exit 0 ;;
      *) usage >&2; die "unknown option: $1" ;;
    esac
  done
  [[ $clusters =~ ^[1-9][0-9]*$ ]] || die "--clusters must be a positive integer, got '$clusters'"
  case "$method" in
    gls | ml | closed-form | fixed-only | merhav) ;;
    *) die "--method must be gls, ml, closed-form, fixed-only or merhav, got '$method'" ;;
  esac
  [[ -z $sweep || $sweep =~ ^[1-9][0-9]*(,[1-9][0-9]*)*$ ]] ||
    die "--sweep must be a comma list of positive integers, got '$sweep'"
  # Merhav integrates over one vibration period (1 kHz): at 2 kHz it would have 2 samples per
  # period and report every instant invalid. 32 samples per period is comfortable.
  if [ "$method" = merhav ]; then rate=32000; else rate=2000; fi
  [[ $speed = auto || $speed =~ ^[0-9]+([.][0-9]+)?$ ]] ||
    die "--speed must be a positive number, got '$speed'"
  mkdir -p "$out"
  out=$(cd "$out" && pwd)
  case "$out" in
    /tmp | /tmp/*) [ "$offline" = 1 ] ||
      die "--out $out: the QEMU guest of the bus run has its own /tmp; choose another folder" ;;
  esac
}

on_error() {
  local rc=$?
  echo "run-main: FAILED (exit $rc) while $step" >&2
  exit "$rc"
}

banner() {
  step=$1
  echo
  echo "== $1"
}

install_deps() {
  banner "installing missing Debian packages (scripts/deps.sh)"
  "$repo/scripts/deps.sh"
}

build_tools() {
  banner "configuring and building gyrolessd and gyroless-hil in build/main"
  cmake -S "$repo" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
        -DGYROLESS_BUILD_TESTS=OFF -DGYROLESS_BUILD_BENCHMARKS=OFF
  cmake --build "$build" --target gyrolessd gyroless-hil -j "${JOBS:-$(nproc)}"
  hil="$build/hil/gyroless-hil"
  daemon="$build/daemon/gyrolessd"
}

# run_chain DIR N REPORT: simulate N clusters into DIR/sim, replay with $method, compare.
# With REPORT=yes, also writes DIR/report.md and DIR/summary.json. compare's summary goes to
# stdout and to DIR/summary.txt.
run_chain() {
  local dir=$1 n=$2 report=$3
  # No result of an earlier run may survive a failed step and look current.
  rm -f "$dir/rates.csv" "$dir/rates.csv.partial" "$dir/report.md" "$dir/summary.json" \
        "$dir/summary.txt"

  banner "simulating the rocket: $n clusters, paper errors, $rate Hz, 0.25 s -> $dir/sim"
  "$hil" -q simulate --scenario rocket --clusters "$n" --errors paper --rate "$rate" \
         --out "$dir/sim"

  banner "replaying through gyrolessd (method $method) -> $dir/rates.csv"
  # simulate pins method = "gls"; the replay runs the requested method on the same config.
  sed "s/^method = \"gls\"\$/method = \"$method\"/" "$dir/sim/config.toml" > "$dir/config.toml"
  grep -q "^method = \"$method\"\$" "$dir/config.toml" ||
    { echo "run-main: could not set the method in $dir/config.toml" >&2; return 1; }
  "$daemon" --log-level warn --config "$dir/config.toml" --replay "$dir/sim/samples.csv" \
            --output "$dir/rates.csv"

  banner "comparing the estimates with the truth"
  # Run inside DIR so that the report names its inputs relative to it (sim/truth.csv, rates.csv).
  local args=(compare --truth sim/truth.csv --rates rates.csv)
  if [ "$report" = yes ]; then args+=(--report report.md --json summary.json); fi
  if [ -n "$max_rms" ]; then args+=(--max-rms "$max_rms"); fi
  (cd "$dir" && "$hil" -q "${args[@]}") | tee "$dir/summary.txt"
}

run_sweep() {
  local n
  for n in ${sweep//,/ }; do run_chain "$out/sweep/m$n" "$n" no; done
  banner "RMS rate error vs cluster count (method $method, paper errors, rad/s)"
  printf '%8s %12s %12s %12s\n' clusters p q r
  for n in ${sweep//,/ }; do
    # compare's summary rows: "axis unit n RMS bias ..."
    awk -v n="$n" '$1 == "p" { p = $4 } $1 == "q" { q = $4 } $1 == "r" { r = $4 }
                   END { printf "%8s %12s %12s %12s\n", n, p, q, r }' "$out/sweep/m$n/summary.txt"
  done
}

# run_hil: the main job proper, over the bus. The rocket is simulated with a 16-bit ADC at
# 12.5 mV/g: the paper's 12.2 mg quantisation step, but +-400 g, because the vibrating sensors'
# Coriolis channels reach ~330 g (docs/simulator.md) and would saturate the paper's 12-bit +-25 g
# converter, whose frames the daemon rightly rejects.
run_hil() {
  rm -rf "$out/run" "$out/sim"
  banner "simulating the rocket: $clusters clusters, paper errors, $rate Hz, 0.25 s -> $out/sim"
  "$hil" -q simulate --scenario rocket --clusters "$clusters" --errors paper --rate "$rate" \
         --adc-bits 16 --sensitivity-v-per-g 0.0125 --out "$out/sim"
  sed -i "s/^method = \"gls\"\$/method = \"$method\"/" "$out/sim/config.toml"
  local probe
  probe=$("$repo/hil/vm/with-vcan" --probe)
  if [ "$speed" = auto ]; then
    # In the QEMU guest the daemon cannot keep up with 10 clusters' 20000 frames/s in real
    # time (measured: 65 % of the instants estimated at speed 1); a fifth of it is comfortable.
    case "$probe" in qemu*) speed=0.2 ;; *) speed=1 ;; esac
  fi
  local args=(run --sim "$out/sim" --out "$out/run" --gyrolessd "$daemon" --speed "$speed")
  if [ "$offline" = 1 ]; then
    banner "gyroless-hil run --offline: gyrolessd --replay of the frames (no bus)"
    args+=(--offline)
  else
    banner "gyroless-hil run: the live gyrolessd on vcan0, speed $speed (with-vcan: $probe)"
  fi
  (cd "$out" && "$hil" "${args[@]}")
  if [ -n "$max_rms" ]; then
    banner "acceptance limits on the bus run's estimates"
    (cd "$out/run" && "$hil" -q compare --truth ../sim/truth.csv --rates capture.log \
       --max-rms "$max_rms") | tee "$out/run/acceptance.txt"
  fi
}

main() {
  parse_args "$@"
  trap on_error ERR
  local start=$SECONDS
  install_deps
  build_tools
  run_hil
  [ -z "$sweep" ] || run_sweep
  step="finishing"
  echo
  echo "run-main: done in $((SECONDS - start)) s (method $method, $clusters clusters)."
  echo "report:   $out/run/report.md"
  echo "plots:    $out/run/plots/ (p q r pdot qdot rdot .png: estimated vs true)"
  echo "checks:   $out/run/checks.txt"
}

main "$@"
