#!/usr/bin/env bash
# Runs every test: installs dependencies, builds with warnings as errors, runs ctest (Catch2 on PoCL,
# CLI end-to-end, install check), then the Python bindings' pytest suite and the sanitizer build.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-deps.sh
export PPRT_DATA_DIR="${PPRT_DATA_DIR:-$(cd .. && pwd)/shared/data}"
export POCL_MAX_PTHREAD_COUNT="${POCL_MAX_PTHREAD_COUNT:-2}"
jobs="${PPRT_JOBS:-2}"
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DPPRT_WERROR=ON
cmake --build build -j"$jobs"
(cd build && ctest --output-on-failure -j"$jobs")
for extra in scripts/test-python.sh scripts/test-sanitizers.sh; do
  if [ -x "$extra" ]; then "./$extra"; fi
done
echo "pprt: all tests passed"
