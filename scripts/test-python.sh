#!/usr/bin/env bash
# The Python bindings' tests: a venv at build-python/venv, `pip install ./bindings/python` (which
# builds libpprt from this tree into the package), then the pytest suite against the installed
# package. Called by scripts/test.sh after the C++ tests; runs on its own as well.
# PPRT_PYTHON_LIBRARY=PATH/libpprt.so.N tests the sources against that library instead (no build).
set -euo pipefail
cd "$(dirname "$0")/.."
root="$PWD"
export PPRT_DATA_DIR="${PPRT_DATA_DIR:-$(cd .. && pwd)/shared/data}"
export POCL_MAX_PTHREAD_COUNT="${POCL_MAX_PTHREAD_COUNT:-2}"
export CMAKE_BUILD_PARALLEL_LEVEL="${CMAKE_BUILD_PARALLEL_LEVEL:-${PPRT_JOBS:-2}}"
# Makefiles: the kept build folder must not depend on a ninja that pip's isolated build env
# downloaded into a temporary folder.
export CMAKE_GENERATOR="${CMAKE_GENERATOR:-Unix Makefiles}"

venv=build-python/venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/python" -m pip install -q --upgrade pip
fi
py="$root/$venv/bin/python"
"$py" -m pip install -q numpy pytest pyopencl matplotlib
if [ -n "${PPRT_PYTHON_LIBRARY:-}" ]; then
  # Development: the sources in bindings/python/src against an already built libpprt.so.N (e.g.
  # PPRT_PYTHON_LIBRARY=build/lib/libpprt.so.1), without building the library again.
  export PPRT_LIBRARY="$(realpath "$PPRT_PYTHON_LIBRARY")"
  export PYTHONPATH="$root/bindings/python/src${PYTHONPATH:+:$PYTHONPATH}"
else
  unset PPRT_LIBRARY  # test the library installed into the package, not a build tree's
  # The package exactly as users install it; build-dir keeps the library build between runs.
  "$py" -m pip install -q ./bindings/python -C build-dir="$root/build-python/skbuild"
fi
# From outside the source tree, so `import pprt` is the installed package.
# -rs lists every skip with its reason (the data suite when PPRT_DATA_DIR is absent); under
# PPRT_NO_SKIP=1 the suite's conftest makes a skip a failure, and check-skips.sh says so too.
cd build-python
"$py" -m pytest -q -rs -p no:cacheprovider "$root/bindings/python/tests" "$@" 2>&1 | tee pytest.log
"$root/scripts/check-skips.sh" pytest.log pytest
echo "pprt: Python tests passed"
