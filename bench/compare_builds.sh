#!/usr/bin/env bash
# bench/compare_builds.sh BASE_BUILD NEW_BUILD [MESH] [RUNS]: the same bakes with two builds of pprt,
# interleaved (base, new, base, new, ...) so both see the same machine load, and the ratio of the
# medians. Figures: one-shot bunny level 4 grey (bake, save, loaded mesh to written transport, peak
# RSS), and the progressive bake's publication times (warm cache, no overlap).
# Prints a table and writes compare_builds.csv in the current folder.
set -euo pipefail
base="$1"; new="$2"
mesh="${3:-${PPRT_DATA_DIR:-$(dirname "$0")/../../shared/data}/meshes/bun_zipper.ply}"
runs="${4:-3}"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
csv=compare_builds.csv
echo "build,run,metric,value" > "$csv"

bake() {  # bake <build> <tag> <run>
  local out="$work/$2.pprt" log="$work/$2.log"
  /usr/bin/time -f "%e %M" -o "$work/time" "$1/apps/pprt" bake "$mesh" --level 4 --bounces 2 --albedo 0.8,0.8,0.8 \
    -o "$out" > "$log" 2>/dev/null
  read -r wall rss < "$work/time"
  # The bake's own report: "published at X ms"; the new build also prints bake + save.
  local bakems
  bakems=$(sed -n 's/.*published at \([0-9.]*\) ms.*/\1/p' "$log" | tail -1)
  echo "$2,$3,wall_s,$wall" >> "$csv"
  echo "$2,$3,peak_rss_mib,$(awk "BEGIN{print $rss/1024}")" >> "$csv"
  echo "$2,$3,bake_ms,$bakems" >> "$csv"
  local total
  total=$(sed -n 's/.*loaded mesh to written transport \([0-9.]*\) ms.*/\1/p' "$log")
  [ -n "$total" ] && echo "$2,$3,mesh_to_file_ms,$total" >> "$csv"
  rm -f "$out"
}

progressive() {  # progressive <build> <tag> <run>
  "$1/bench/pprt-bench-progressive" "$mesh" --levels 4 --csv "$work/p.csv" ${4:-} > /dev/null 2>&1
  # cache,overlap,level,...,published_ms: the warm, no-overlap rows.
  awk -F, -v tag="$2" -v run="$3" '$1=="warm" && $2=="off" {print tag "," run ",L" $3 "_ms," $7}' "$work/p.csv" >> "$csv"
}

baseOnly=""
if { "$base/bench/pprt-bench-progressive" 2>&1 || true; } | grep -q -- --only; then baseOnly="--only warm-off"; fi
for r in $(seq "$runs"); do
  bake "$base" base "$r"
  bake "$new" new "$r"
  # A base build older than pprt-bench-progressive's --only (before 3680fb1) runs every configuration.
  progressive "$base" base "$r" "$baseOnly"
  progressive "$new" new "$r" "--only warm-off"
done

python3 - "$csv" <<'PY'
import csv, statistics, sys
rows = list(csv.DictReader(open(sys.argv[1])))
metrics = []
for r in rows:
    if r["metric"] not in metrics:
        metrics.append(r["metric"])
def med(build, m):
    v = [float(r["value"]) for r in rows if r["build"] == build and r["metric"] == m and r["value"]]
    return statistics.median(v) if v else None
print("%-18s %12s %12s %8s" % ("metric (median)", "base", "new", "new/base"))
for m in metrics:
    b, n = med("base", m), med("new", m)
    ratio = "%.3f" % (n / b) if b and n else "-"
    print("%-18s %12s %12s %8s" % (m, "%.1f" % b if b else "-", "%.1f" % n if n else "-", ratio))
PY
echo "wrote $csv"
