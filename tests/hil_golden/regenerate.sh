#!/usr/bin/env bash
# Regenerates the golden HIL case (run DELIBERATELY, then review and commit the diff):
#   rocket-short/samples.log       a short rocket flight as CAN FD sample frames (candump -l)
#   rocket-short/config.toml       the daemon's configuration for it
#   rocket-short/truth.csv         the true motion
#   rocket-short/expect.toml       the scenario checks of gyroless-hil run
#   rocket-short/samples.log.chk   the expected output: the daemon's rate-state frames decoded
#                                  (gyrolessd --replay, then gyroless-hil decode)
# Usage: tests/hil_golden/regenerate.sh BUILD_DIR
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
build=${1:?usage: regenerate.sh BUILD_DIR}
hil=$build/hil/gyroless-hil daemon=$build/daemon/gyrolessd
dir=$here/rocket-short
rm -rf "$dir" && mkdir -p "$dir"
# 0.05 s, 2 clusters, the paper's errors; 16-bit ADC at 12.5 mV/g (the paper's 12.2 mg step,
# +-400 g) so that no frame saturates.
"$hil" -q simulate --scenario rocket --clusters 2 --duration 0.05 --adc-bits 16 \
    --sensitivity-v-per-g 0.0125 --out "$dir"
rm "$dir/samples.csv"
"$daemon" --log-level warn --config "$dir/config.toml" --replay "$dir/samples.log" \
    --output "$dir/out.log"
"$hil" decode "$dir/out.log" > "$dir/samples.log.chk"
rm "$dir/out.log"
echo "regenerated $dir ($(wc -l < "$dir/samples.log") frames, $(($(wc -l < "$dir/samples.log.chk") - 1)) estimates); review with git diff"
