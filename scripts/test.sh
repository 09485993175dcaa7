#!/usr/bin/env bash
# Runs every test: installs dependencies, builds with warnings as errors, runs ctest (the core suite
# of Catch2 tests on PoCL, CLI end to end and the install check; then the real-data suite, which
# ctest reports as skipped when PPRT_DATA_DIR is absent), the Python bindings' pytest suite and the
# sanitizer builds (ASan + UBSan over the suites; TSan over the thread-safety tests). PPRT_NO_SKIP=1 (set by .ci/run) turns every skip into a failure.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-deps.sh
export PPRT_DATA_DIR="${PPRT_DATA_DIR:-$(cd .. && pwd)/shared/data}"
export POCL_MAX_PTHREAD_COUNT="${POCL_MAX_PTHREAD_COUNT:-2}"
jobs="${PPRT_JOBS:-2}"
if [ -d "$PPRT_DATA_DIR" ]; then
  echo "pprt: real data at $PPRT_DATA_DIR: the data suite runs"
else
  echo "pprt: no real data at $PPRT_DATA_DIR: the data suite will be reported skipped"
fi
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DPPRT_WERROR=ON
cmake --build build -j"$jobs"
log=build/ctest.log
(cd build && ctest --output-on-failure -j"$jobs") 2>&1 | tee "$log"
./scripts/check-skips.sh "$log" ctest
./scripts/test-python.sh
./scripts/test-sanitizers.sh
./scripts/test-tsan.sh
echo "pprt: all tests passed"
