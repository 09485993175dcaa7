#!/usr/bin/env bash
# AddressSanitizer + UndefinedBehaviorSanitizer build of the library, the CLI and every Catch2 test
# (-DPPRT_SANITIZE=ON into build-asan; no cluster: MPICH's runtime is not instrumented), then every
# ctest entry under it: the core suite, the reference path tracer, the CLI end to end and, where
# the data is, the real-data suite. Run by scripts/test.sh (and so by .ci/run). Any ASan/UBSan
# report fails the test that hit it: UBSan does not recover (-fno-sanitize-recover=undefined), ASan
# aborts on the first error, and LeakSanitizer runs at exit of every test with nothing suppressed.
# The cases tagged [no-sanitizer] measure what a sanitizer changes (RSS, RLIMIT_AS) and are left
# out of this build; the list is printed.
#
#   scripts/test-sanitizers.sh [ctest args...]     e.g. -R test_io to run one test
# Environment: PPRT_JOBS (default 2), PPRT_ASAN_BUILD (default build-asan).
set -euo pipefail
cd "$(dirname "$0")/.."
export PPRT_DATA_DIR="${PPRT_DATA_DIR:-$(cd .. && pwd)/shared/data}"
export POCL_MAX_PTHREAD_COUNT="${POCL_MAX_PTHREAD_COUNT:-2}"
jobs="${PPRT_JOBS:-2}"
build="${PPRT_ASAN_BUILD:-build-asan}"

# GCC's sanitizers (the project's compiler); -O1 keeps the instrumented tests quick.
mkdir -p "$build"
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -g" \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" -DPPRT_SANITIZE=ON -DPPRT_BUILD_APPS=ON -DPPRT_BUILD_CLUSTER=OFF \
  -DPPRT_BUILD_TESTS=ON > "$build/configure.log" 2>&1 || { cat "$build/configure.log"; exit 1; }
cmake --build "$build" -j"$jobs"

export ASAN_OPTIONS="detect_leaks=1:abort_on_error=0:strict_string_checks=1:detect_stack_use_after_return=0:check_initialization_order=1:${ASAN_OPTIONS:-}"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:${UBSAN_OPTIONS:-}"

if [ -f "$build/sanitizer-excluded.txt" ]; then
  echo "pprt: left out of the sanitizer build (they measure what the sanitizer changes): $(cat "$build/sanitizer-excluded.txt")"
fi
log="$build/ctest.log"
(cd "$build" && ctest --output-on-failure -j"$jobs" "$@") 2>&1 | tee "$log"
./scripts/check-skips.sh "$log" ctest
echo "pprt: sanitizer tests passed"
