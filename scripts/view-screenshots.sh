#!/usr/bin/env bash
# The README's pictures of `pprt view` (docs/view/{level0,level4,rotated,split}.png): the browser
# test (tests/view/test_view_browser.py) on the embedded scene at level 4, saving one screenshot per
# state. With --latency it also measures the relight latency on the bunny at level 4 (real data,
# $PPRT_DATA_DIR) and appends it to docs/bench/view_latency.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake --build build -j"${PPRT_JOBS:-2}" --target pprt_cli pprt-test-mesh
export PPRT_BIN="$PWD/build/apps" PPRT_TEST_MESH="$PWD/build/tests/pprt-test-mesh"
export POCL_MAX_PTHREAD_COUNT="${POCL_MAX_PTHREAD_COUNT:-2}"
run() { /usr/bin/python3 -m pytest -q -s -p no:cacheprovider tests/view/test_view_browser.py -k "$1"; }
PPRT_VIEW_MESH=embedded PPRT_VIEW_LEVEL=4 PPRT_VIEW_SHOTS="$PWD/docs/view" run refines
if [ "${1:-}" = "--latency" ]; then
  data="${PPRT_DATA_DIR:-$(cd .. && pwd)/shared/data}"
  out="$PWD/docs/bench/view_latency.txt"
  {
    echo "# $(date -u +%Y-%m-%d) $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"
    echo "# scripts/view-screenshots.sh --latency: tests/view/test_view_browser.py -k latency, bunny, level 4"
  } >> "$out"
  # The browser draws in software (SwiftShader): the same at a quarter of the pixels and less.
  for window in 900x600 300x200; do
    PPRT_VIEW_MESH="$data/meshes/bun_zipper.ply" PPRT_VIEW_LEVEL=4 PPRT_VIEW_WINDOW=$window PPRT_VIEW_LATENCY="$out" run latency
  done
fi
