#!/usr/bin/env bash
# Runs the core benchmarks on the Stanford bunny and writes their tables and CSVs to docs/bench/.
# Usage: bench/run_all.sh [build-dir]   (after cmake --build; takes a few minutes on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
build="${1:-build}"
data="${PPRT_DATA_DIR:-$(cd .. && pwd)/shared/data}"
export PPRT_DATA_DIR="$data" POCL_MAX_PTHREAD_COUNT="${POCL_MAX_PTHREAD_COUNT:-2}"
out=docs/bench
mkdir -p "$out"
bunny="$data/meshes/bun_zipper.ply"
"$build/bench/pprt-bench" "$bunny" --levels 0-4 --bounces 2 --albedo 0.8 --csv "$out/core_grey.csv" | tee "$out/core_grey.txt"
"$build/bench/pprt-bench" "$bunny" --levels 4 --bounces 2 --albedo 0.8 --rgb --csv "$out/core_rgb.csv" | tee "$out/core_rgb.txt"
"$build/bench/pprt-bench-trace" "$bunny" 4 | tee "$out/trace_modes.txt"
# What the bake's per-packet choice of Embree query relies on, ray by ray (exit status 1 if not).
{ "$build/bench/pprt-bench-trace" "$bunny" 4 --check
  "$build/bench/pprt-bench-trace" "$data/meshes/dragon_vrip_res3.ply" 4 --check; } | tee "$out/embree_check.txt"
"$build/bench/pprt-bench-progressive" "$bunny" --levels 4 --bounces 2 --csv "$out/progressive.csv" | tee "$out/progressive.txt"
"$build/bench/pprt-bench-skips" --data "$data" --level 4 --csv "$out/skips.csv" | tee "$out/skips.txt"
# The CLI end to end: loaded mesh to written transport, as a user runs it.
/usr/bin/time -v "$build/apps/pprt" bake "$bunny" --level 4 --bounces 2 --albedo 0.8 -o /tmp/pprt-bench-bunny.pprt \
  2> "$out/cli_bake_time.txt" | tee "$out/cli_bake.txt"
rm -f /tmp/pprt-bench-bunny.pprt
