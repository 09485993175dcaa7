#!/usr/bin/env bash
# bench/repeat_cli.sh [BUILD_DIR] [RUNS]: the CLI bake of the bunny at level 4 (2 bounces, albedo
# 0.8), RUNS times in a row, and the min / median / max of "loaded mesh to written transport" and
# of its parts. This machine's timings drift by 10-20% over minutes (a shared VM), so one run says
# little; writes docs/bench/cli_repeat.csv and prints the summary.
set -euo pipefail
cd "$(dirname "$0")/.."
build="${1:-build}"; runs="${2:-10}"
data="${PPRT_DATA_DIR:-$(cd .. && pwd)/shared/data}"
export POCL_MAX_PTHREAD_COUNT="${POCL_MAX_PTHREAD_COUNT:-2}"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
csv=docs/bench/cli_repeat.csv
echo "run,trace_ms,ds_ms,ir_ms,bake_ms,save_ms,mesh_to_file_ms,peak_rss_mib" > "$csv"
for i in $(seq 1 "$runs"); do
  "$build/apps/pprt" bake "$data/meshes/bun_zipper.ply" --level 4 --bounces 2 --albedo 0.8 -o "$work/T.pprt" \
    > "$work/log" 2>/dev/null
  python3 - "$work/log" "$i" >> "$csv" <<'PY'
import re, sys
t = open(sys.argv[1]).read()
g = lambda p: re.search(p, t).group(1)
print(",".join([sys.argv[2], g(r"trace ([0-9.]+) ms"), g(r"DS ([0-9.]+) ms"), g(r"IR ([0-9.]+) ms"),
                g(r"bake ([0-9.]+) ms \+"), g(r"save ([0-9.]+) ms ="), g(r"written transport ([0-9.]+) ms"),
                g(r"process peak RSS ([0-9.]+) MiB")]))
PY
done
python3 - "$csv" <<'PY'
import csv, statistics, sys
rows = list(csv.DictReader(open(sys.argv[1])))
print(f"{len(rows)} runs of: pprt bake bun_zipper.ply --level 4 --bounces 2 --albedo 0.8")
print(f"{'':18} {'min':>8} {'median':>8} {'max':>8}")
for k in ["trace_ms", "ds_ms", "ir_ms", "bake_ms", "save_ms", "mesh_to_file_ms", "peak_rss_mib"]:
    v = [float(r[k]) for r in rows]
    print(f"{k:18} {min(v):8.1f} {statistics.median(v):8.1f} {max(v):8.1f}")
PY
