#!/usr/bin/env bash
# ThreadSanitizer build of what the thread-safety tests need (-DPPRT_SANITIZE=thread into
# build-tsan: the library and tests/test_thread_safety.cpp, no CLI, no cluster), then those tests.
# Any data race TSan sees fails the run (halt_on_error); tests/tsan.supp names only third-party
# libraries, which are not instrumented (PoCL, Embree, TBB). Run by scripts/test.sh.
#
#   scripts/test-tsan.sh [ctest args...]
# Environment: PPRT_JOBS (default 2), PPRT_TSAN_BUILD (default build-tsan).
set -euo pipefail
cd "$(dirname "$0")/.."
export POCL_MAX_PTHREAD_COUNT="${POCL_MAX_PTHREAD_COUNT:-2}"
jobs="${PPRT_JOBS:-2}"
build="${PPRT_TSAN_BUILD:-build-tsan}"
# TSan's shadow memory needs the classic address-space layout: with high mmap randomisation
# (vm.mmap_rnd_bits > 28 on recent kernels) it aborts with "unexpected memory mapping" unless
# ASLR is off for the process.
if [ -z "${PPRT_TSAN_NO_ASLR:-}" ] && command -v setarch > /dev/null && setarch "$(uname -m)" -R true 2> /dev/null; then
  export PPRT_TSAN_NO_ASLR=1
  exec setarch "$(uname -m)" -R "$0" "$@"
fi

mkdir -p "$build"
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -g" \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" -DPPRT_SANITIZE=thread -DPPRT_BUILD_APPS=OFF -DPPRT_BUILD_CLUSTER=OFF \
  -DPPRT_BUILD_TESTS=ON > "$build/configure.log" 2>&1 || { cat "$build/configure.log"; exit 1; }
cmake --build "$build" -j"$jobs" --target test_thread_safety

export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$PWD/tests/tsan.supp:${TSAN_OPTIONS:-}"
log="$build/ctest.log"
(cd "$build" && ctest --output-on-failure -R '^test_thread_safety$' "$@") 2>&1 | tee "$log"
grep -q "100% tests passed" "$log"
echo "pprt: ThreadSanitizer tests passed"
