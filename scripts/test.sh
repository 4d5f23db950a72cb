#!/usr/bin/env bash
# The whole test suite, as CI runs it: installs what is missing, builds with warnings as
# errors, runs every test, then builds and runs the tests again under ASan+UBSan.
# Usage: scripts/test.sh [--no-sanitizers]
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=$(nproc)

scripts/deps.sh

echo "== build (warnings are errors)"
# -g1 (line tables: backtraces keep file:line) instead of -g: a quarter less compile time on
# Eigen-heavy files, which keeps the whole script under 45 minutes on 2 cores.
cmake -S . -B build/ci -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DGYROLESS_WERROR=ON \
      -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O2 -g1 -DNDEBUG"
cmake --build build/ci -j "$jobs"
echo "== tests"
ctest --test-dir build/ci --output-on-failure -j "$jobs"

if [ "${1:-}" != "--no-sanitizers" ]; then
  echo "== fuzzing the CAN frame decoder and the candump parser (ASan + UBSan, bounded)"
  can-protocol/fuzz/run.sh "${GYROLESS_FUZZ_SECONDS:-30}"

  echo "== build (ASan + UBSan)"
  # -O1 keeps Eigen's bounds assertions on and the statistical tests quick; -g1 is enough for
  # the sanitizers' reports (file:line) and compiles a third faster than -g.
  cmake -S . -B build/asan -G Ninja -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS_DEBUG="-O1 -g1" -DGYROLESS_WERROR=ON \
        -DGYROLESS_SANITIZE=ON -DGYROLESS_BUILD_BENCHMARKS=OFF
  cmake --build build/asan -j "$jobs"
  echo "== tests under ASan + UBSan"
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    ctest --test-dir build/asan --output-on-failure -j "$jobs"
fi
