#!/usr/bin/env bash
# The master's memory (issue 22): its whole-process peak (VmHWM, the report's peak_rss_bytes)
# against the final transport T, V1 and V2 at P = 2, beside the single-node bake (P = 1), on the
# bunny to level R (default 4: T = 210.6 MiB, large enough that T, not the runtime, dominates).
# Prints one line per run and writes docs/bench/cluster_master_peak.txt; exits 1 if a master's
# peak exceeds 2x T.
# The peak is also read from outside: /proc/PID/status VmHWM of the rank-0 process (PMI_RANK=0 in
# its environment), polled until it exits, so a binary without these report keys (CLUSTER_BIN=
# an older build's pprt-cluster; OUT=file) is measured the same way.
#   bench/cluster_master_peak.sh [BUILD_DIR] [DATA_DIR]    (R=3 for a quicker, less telling run)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$here")
build=${1:-$root/build}
data=${2:-$root/../shared/data}
R=${R:-4}
cluster=${CLUSTER_BIN:-$build/apps/pprt-cluster/pprt-cluster}
[ -x "$cluster" ] || { echo "no $cluster" >&2; exit 1; }
[ -f "$data/meshes/bun_zipper.ply" ] || { echo "no $data/meshes/bun_zipper.ply" >&2; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
out=${OUT:-$root/docs/bench/cluster_master_peak.txt}
{
  echo "# bench/cluster_master_peak.sh: master's whole-process peak (VmHWM) vs the final T"
  echo "# bunny (bun_zipper.ply), levels 0..$R, 8 bounces; $(lscpu | sed -n 's/^Model name: *//p' | head -1), $(nproc) CPUs; $(date -u +%F)"
  echo "# binary: $cluster"
  echo "# run  mode  T_MiB  peak_MiB  peak/T  before_levels_MiB  (peak-before)/T  polled_peak_MiB   (peak: the larger of the report's and the polled)"
} > "$work/table"
bad=0
for run in "1 auto" "2 v2" "2 v1"; do
  set -- $run
  timeout 1800 mpiexec -n "$1" "$cluster" "$data/meshes/bun_zipper.ply" --max-level "$R" --bounces 8 --mode "$2" -q \
    -o "$work/p$1$2.pprt" > "$work/log" 2>&1 &
  job=$!
  # Rank 0's VmHWM, polled (the keeper and the rank both carry PMI_RANK=0: the larger is the rank).
  polled=0
  while kill -0 "$job" 2> /dev/null; do
    for p in $(pgrep -f "$cluster" || true); do
      tr '\0' '\n' 2> /dev/null < /proc/$p/environ | grep -qx 'PMI_RANK=0' || continue
      kb=$(awk '/^VmHWM:/ {print $2}' 2> /dev/null < /proc/$p/status || echo 0)
      [ "${kb:-0}" -gt "$polled" ] && polled=$kb
    done
    sleep 0.2
  done
  wait "$job" || { tail -20 "$work/log"; exit 1; }
  line=$(python3 - "$work/p$1$2.report.json" "$1" "$2" "$polled" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
M = 1 << 20
polled = int(sys.argv[4]) * 1024
T = j.get("final_transport_bytes") or j["levels"][-1]["transport_bytes"]
# The larger of the report's (VmHWM when the report is written) and the polled one (its whole life).
peak = max(j.get("peak_rss_bytes") or 0, polled)
before = j.get("rss_before_levels_bytes", 0)
print(f"P={sys.argv[2]}  {sys.argv[3]:4s}  {T / M:6.1f}  {peak / M:8.1f}  {peak / T:6.2f}  {before / M:8.1f}  "
      f"{(peak - before) / T if before else float('nan'):6.2f}  {polled / M:8.1f}")
PY
)
  echo "$line" | tee -a "$work/table"
  ratio=$(echo "$line" | awk '{print $5}')
  [ "$1" = 1 ] || awk -v r="$ratio" 'BEGIN { exit !(r <= 2) }' || bad=1
done
cp "$work/table" "$out"
echo "wrote $out"
[ "$bad" = 0 ] || { echo "a master's peak exceeds 2x the final T" >&2; exit 1; }
