#!/usr/bin/env bash
# Bit-for-bit check of a refactor: bakes the bunny (progressive levels 0-4 grey and RGB, one-shot
# level 3, pprt-cluster P = 3 in V1 and V2 at level 3) with BUILD's binaries into OUT, and, given REF
# (an earlier run of this script), compares every file with tolerance 0.
#   bench/check_bits.sh BUILD OUT [REF]
# Reads the bunny from $PPRT_DATA_DIR (default ../shared/data).
set -euo pipefail
build=$(cd "$1" && pwd); out=$2; ref=${3:-}
data="${PPRT_DATA_DIR:-$(cd "$(dirname "$0")/../.." && pwd)/shared/data}"
mesh="$data/meshes/bun_zipper.ply"
[ -f "$mesh" ] || { echo "check_bits.sh: no bunny at $mesh (set PPRT_DATA_DIR)" >&2; exit 1; }
pprt="$build/apps/pprt"; cluster="$build/apps/pprt-cluster/pprt-cluster"
mkdir -p "$out"
"$pprt" bake "$mesh" --progressive --level 4 -q -o "$out/grey.pprt"
"$pprt" bake "$mesh" --progressive --level 4 --albedo 0.8,0.6,0.4 -q -o "$out/rgb.pprt"
"$pprt" bake "$mesh" --level 3 -q -o "$out/oneshot.pprt"
for m in v1 v2; do
  timeout 600 mpiexec -n 3 "$cluster" "$mesh" --max-level 3 --mode $m -q -o "$out/cluster_$m.pprt"
done
[ -n "$ref" ] || { echo "check_bits.sh: wrote $out"; exit 0; }
n=0
for f in "$ref"/*.pprt; do
  b=$(basename "$f")
  "$cluster" compare "$f" "$out/$b" --tolerance 0 > /dev/null || { echo "DIFFERS: $b"; n=$((n + 1)); }
done
echo "check_bits.sh: $(ls "$ref"/*.pprt | wc -l) files compared, $n differ"
[ "$n" = 0 ]
