#!/usr/bin/env bash
# Regenerates the golden replay files. Do this only deliberately, in a commit of its own that
# says why the expected output changed (an estimator change, a format change), never to make a
# failing test pass.
#
#   tests/golden/regenerate.sh BUILD_DIR            # rewrites the *.chk files from the samples
#   tests/golden/regenerate.sh BUILD_DIR --samples  # also re-simulates the input samples
#
# Inputs (NAME.samples.csv, NAME.truth.csv) and the configurations replayed over them
# (NAME.CONFIG.toml, expected output NAME.CONFIG.rates.csv.chk):
#   rocket2  the first 50 ms of the nominal rocket flight, 2 clusters, the paper's errors
#   stuck1   100 ms, 1 cluster, V1 stuck from 0.05 s (50 mg noise, 16-bit ADC quantisation)
#   bias2    100 ms, 2 clusters, F2 of cluster 1 biased +2 g on y from 0.05 s (same errors)
set -euo pipefail
build=${1:?usage: regenerate.sh BUILD_DIR [--samples]}
here=$(cd "$(dirname "$0")" && pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

if [ "${2:-}" = "--samples" ]; then
  hil="$build/hil/gyroless-hil"
  "$hil" -q simulate --scenario rocket --clusters 2 --seed 1 --duration 0.05 \
      --errors paper --out "$tmp/rocket2"
  fault_errors=(--errors noise,quantization --adc-bits 16 --sensitivity-v-per-g 0.0125)
  "$hil" -q simulate --scenario rocket --clusters 1 --seed 1 --duration 0.1 "${fault_errors[@]}" \
      --fault stuck --fault-sensor 4 --fault-start 0.05 --out "$tmp/stuck1"
  "$hil" -q simulate --scenario rocket --clusters 2 --seed 1 --duration 0.1 "${fault_errors[@]}" \
      --fault bias --fault-sensor 2 --fault-axis 1 --fault-start 0.05 --fault-end 0.1 \
      --out "$tmp/bias2"
  for input in rocket2 stuck1 bias2; do
    cp "$tmp/$input/samples.csv" "$here/$input.samples.csv"
    cp "$tmp/$input/truth.csv" "$here/$input.truth.csv"
  done
fi
for cfg in "$here"/*.*.toml; do
  name=$(basename "$cfg" .toml)
  input=${name%%.*}
  "$build/daemon/gyrolessd" --log-level warn --config "$cfg" \
      --replay "$here/$input.samples.csv" --output "$tmp/$name.rates.csv"
  cp "$tmp/$name.rates.csv" "$here/$name.rates.csv.chk"
  echo "regenerated $name.rates.csv.chk"
done
