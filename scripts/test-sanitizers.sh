#!/usr/bin/env bash
# AddressSanitizer + UndefinedBehaviorSanitizer build of the library and the Catch2 tests
# (-DPPRT_SANITIZE=ON into build-asan, no CLI, no cluster), then the fast Catch2 tests under it.
# Run by scripts/test.sh (and so by .ci/run). Any ASan/UBSan report fails the test that hit it:
# UBSan does not recover (-fno-sanitize-recover=undefined), ASan aborts on the first error, and
# LeakSanitizer runs at exit of every test with nothing suppressed (PoCL, LLVM, Embree and TBB
# leak nothing it reports here; should a runtime ever do, add a suppressions file by library
# name through LSAN_OPTIONS rather than detect_leaks=0).
#
#   scripts/test-sanitizers.sh [ctest args...]     e.g. -R test_io to run one test
# Environment: PPRT_JOBS (default 2), PPRT_ASAN_BUILD (default build-asan), PPRT_ASAN_ALL=1 runs
# test_reference (Monte Carlo path tracing, the slowest by far) too.
set -euo pipefail
cd "$(dirname "$0")/.."
export PPRT_DATA_DIR="${PPRT_DATA_DIR:-$(cd .. && pwd)/shared/data}"
export POCL_MAX_PTHREAD_COUNT="${POCL_MAX_PTHREAD_COUNT:-2}"
jobs="${PPRT_JOBS:-2}"
build="${PPRT_ASAN_BUILD:-build-asan}"

# GCC's sanitizers (the project's compiler); -O1 keeps the instrumented tests quick.
mkdir -p "$build"
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -g" \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" -DPPRT_SANITIZE=ON -DPPRT_BUILD_APPS=OFF -DPPRT_BUILD_CLUSTER=OFF \
  -DPPRT_BUILD_TESTS=ON > "$build/configure.log" 2>&1 || { cat "$build/configure.log"; exit 1; }
cmake --build "$build" -j"$jobs"

export ASAN_OPTIONS="detect_leaks=1:abort_on_error=0:strict_string_checks=1:detect_stack_use_after_return=0:check_initialization_order=1:${ASAN_OPTIONS:-}"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:${UBSAN_OPTIONS:-}"

# The fast tests: every Catch2 executable (about a minute on 2 cores under ASan) except the reference
# path tracer's (another ~45 s of Monte Carlo through code the render tests already cover).
exclude='^test_reference$'
args=(--output-on-failure -j"$jobs")
if [ "${PPRT_ASAN_ALL:-0}" != 1 ]; then args+=(-E "$exclude"); fi
(cd "$build" && ctest "${args[@]}" "$@")
echo "pprt: sanitizer tests passed"
