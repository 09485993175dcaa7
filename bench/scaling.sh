#!/usr/bin/env bash
# Bake time and peak memory against vertex count and level (issue 20, item 3): the bunny as it is
# and midpoint-subdivided once and twice (bench/subdivide_mesh.py: 140,235 and 557,164 vertices), at
# level 4, and the bunny at level 5; 2 bounces, grey 0.8, one process each, dense and with
# --compress-keep (a quarter of the cells). Prints a table and writes CSV, with the final level's
# stage times and the nonzeros of A (the interreflection matrix: IR's work is proportional to them).
#   bench/scaling.sh BUILD_DIR [OUT.csv]      (reads the bunny from $PPRT_DATA_DIR, default ../shared/data)
set -euo pipefail
build=${1:?usage: bench/scaling.sh BUILD_DIR [OUT.csv]}
csv=${2:-scaling.csv}
root=$(cd "$(dirname "$0")/.." && pwd)
data="${PPRT_DATA_DIR:-$(cd "$root/.." && pwd)/shared/data}"
bunny="$data/meshes/bun_zipper.ply"
[ -f "$bunny" ] || { echo "scaling.sh: no bunny at $bunny (set PPRT_DATA_DIR)" >&2; exit 1; }
python=${PYTHON:-python3}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
echo "scaling.sh: bunny from $bunny; $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) cores"
"$python" "$root/bench/subdivide_mesh.py" "$bunny" "$work/s1.ply" --times 1
"$python" "$root/bench/subdivide_mesh.py" "$bunny" "$work/s2.ply" --times 2
echo "mesh,vertices,level,form,bake_ms,peak_mib,transport_mib,stored_mib,trace_ms,ds_ms,ir_ms,ir_nnz" > "$csv"
printf "%-10s %9s %5s %-8s %10s %10s %12s %10s %8s %6s %7s %9s %9s\n" mesh vertices level form "bake s" "peak MiB" \
  "dense MiB" "kept MiB" "trace s" "DS s" "IR s" "nnz(A) M" "IR ns/nnz"
run() {  # name mesh level form
  local name=$1 mesh=$2 level=$3 form=$4 cells extra=()
  cells=$((6 << (2 * level)))
  [ "$form" = compact ] && extra=(--compress-keep $((cells / 4)))
  "$build/apps/pprt" bake "$mesh" --level "$level" --bounces 2 -o "$work/T.pprt" --report "$work/report.json" \
    "${extra[@]}" > "$work/log" 2>&1
  local vertices bake peak dense stored trace ds ir nnz
  vertices=$(sed -n "s/^scene: \([0-9,]*\) vertices.*/\1/p" "$work/log" | head -1 | tr -d ,)
  bake=$(sed -n 's/.*| bake \([0-9.]*\) ms.*/\1/p' "$work/log")
  peak=$(sed -n 's/.*process peak RSS \([0-9.]*\) MiB.*/\1/p' "$work/log")
  dense=$(sed -n 's/.*than the \([0-9.]*\) MiB transport.*/\1/p' "$work/log")
  stored=$(sed -n 's/.* \([0-9.]*\) MiB in memory.*/\1/p' "$work/log")
  stored=${stored:-$dense}
  local stages  # the final level's trace, DS, IR ms and nnz(A)
  stages=$("$python" -c 'import json, sys; l = json.load(open(sys.argv[1]))["levels"][-1]
print(l["trace_ms"], l["ds_ms"], l["ir_ms"], l["ir_nnz"])' "$work/report.json")
  read -r trace ds ir nnz <<< "$stages"
  echo "$name,$vertices,$level,$form,$bake,$peak,$dense,$stored,$trace,$ds,$ir,$nnz" >> "$csv"
  printf "%-10s %9s %5s %-8s %10.1f %10.0f %12.1f %10.1f %8.1f %6.1f %7.1f %9.1f %9.0f\n" "$name" "$vertices" "$level" \
    "$form" "$(echo "$bake / 1000" | bc -l)" "$peak" "$dense" "$stored" "$(echo "$trace / 1000" | bc -l)" \
    "$(echo "$ds / 1000" | bc -l)" "$(echo "$ir / 1000" | bc -l)" "$(echo "$nnz / 1000000" | bc -l)" \
    "$(echo "$ir * 1000000 / $nnz" | bc -l)"
}
for form in dense compact; do
  run bunny "$bunny" 4 $form
  run bunny-s1 "$work/s1.ply" 4 $form
  run bunny-s2 "$work/s2.ply" 4 $form
  run bunny "$bunny" 5 $form
done
echo "wrote $csv"
