#!/usr/bin/env bash
# pprt-cluster benchmark (issue 5): on this machine, under mpiexec,
#   1. the threshold model's prediction error on three scenes of different openness (a bunny on a
#      plane, a nearly closed box, a convex sphere), V1 and V2 each (P = 3);
#   2. bytes broadcast per level with and without zlib, ratio and time; computation to communication
#      per pass (V1, bunny on a plane);
#   3. time to each level for P = 1..4 (the bunny; P = 1 is the single-node bake; past 2 ranks the
#      2 cores are oversubscribed);
#   4. the paper's cluster (12 nodes, Gigabit Ethernet) predicted by the calibrated model for the
#      bunny, levels 0-4, beside the paper's Table 2.
# Writes docs/cluster_bench.md, docs/cluster_*.csv and the Figure-7-like timelines docs/cluster_timeline_v{1,2}.png
# (drawn by bench/plot_timeline.py from the timeline CSVs).
#   bench/cluster_bench.sh [BUILD_DIR] [DATA_DIR]   (QUICK=1: smaller levels, for a smoke run)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$here")
build=${1:-$root/build-cluster}
data=${2:-$root/../shared/data}
cluster="$build/apps/pprt-cluster/pprt-cluster"
[ -x "$cluster" ] || { echo "no $cluster: build with PPRT_BUILD_CLUSTER=ON"; exit 1; }
out="$root/docs"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
R=${R:-3}          # last level of the model and broadcast runs
RP=${RP:-3}        # last level of the P = 1..4 runs
RPAPER=${RPAPER:-4}
[ "${QUICK:-0}" = 1 ] && R=2 RP=2 RPAPER=2
# Each run's whole output goes to run.log; a failed run stops the benchmark with its tail.
mpi() {
  local n=$1; shift
  if ! timeout 1800 mpiexec -n "$n" "$cluster" "$@" > run.log 2>&1; then
    echo "FAILED: mpiexec -n $n pprt-cluster $*"; tail -30 run.log; exit 1
  fi
  cat run.log
}

"$cluster" make-scene "bunny-plane:$data/meshes/bun_zipper.ply" -o bunny_plane.ply
"$cluster" make-scene box --detail 6 -o box.ply
"$cluster" make-scene sphere --detail 4 -o sphere.ply
cp "$data/meshes/bun_zipper.ply" bunny.ply

# 1. Model error: each scene in both modes; every run logs the model's forecast for both.
for scene in bunny_plane box sphere; do
  for mode in v1 v2; do
    echo "== model: $scene $mode"
    mpi 3 $scene.ply --max-level $R --bounces 8 --mode $mode -o m_${scene}_$mode.pprt | grep -E "^model|ready" || true
  done
done
# auto on the open and the closed scene: what it picks, and what happened.
for scene in bunny_plane box; do
  echo "== auto: $scene"
  mpi 3 $scene.ply --max-level $R --bounces 8 --mode auto -o a_$scene.pprt | grep -E "^model" || true
done

# 2. Broadcasts with and without zlib (V1 on the bunny on a plane; section 1 ran --compress auto).
echo "== V1 with zlib forced on"
mpi 3 bunny_plane.ply --max-level $R --bounces 8 --mode v1 --compress on -o zlib_bunny_plane.pprt | grep -E "ready" || true
echo "== V1 without zlib"
mpi 3 bunny_plane.ply --max-level $R --bounces 8 --mode v1 --compress off -o raw_bunny_plane.pprt | grep -E "ready" || true

# 3. Time to each level, P = 1..4, on the bunny (auto: V2, the last level by the model).
for p in 1 2 3 4; do
  echo "== P = $p"
  mpi $p bunny.ply --max-level $RP --bounces 8 --mode auto -o p$p.pprt | grep -E "ready|published" || true
done

# 4. Calibration run for the paper's setup: the bunny to level RPAPER (V2 and V1, P = 3).
echo "== bunny to level $RPAPER"
mpi 3 bunny.ply --max-level $RPAPER --bounces 8 --mode v2 -o paper_v2.pprt | grep -E "ready|^model" || true
for nodes in 2 4 6 8 10 12; do
  "$cluster" predict paper_v2.report.json --nodes $nodes --link-mbs 117 --threads-per-node 4 --levels 0 "$RPAPER" \
    --json paper$nodes.json > /dev/null
done
"$cluster" predict paper_v2.report.json --nodes 12 --link-mbs 117 --threads-per-node 4 --levels 0 "$RPAPER"

mkdir -p "$out"
for m in v1 v2; do
  cp "m_bunny_plane_$m.timeline.csv" "$out/cluster_timeline_$m.csv"
  cp "m_bunny_plane_$m.timeline.levels.csv" "$out/cluster_timeline_$m.levels.csv"
  "$here/plot_timeline.py" "$out/cluster_timeline_$m" > /dev/null
done
python3 "$here/cluster_report.py" "$work" "$out" "$R" "$RP" "$RPAPER"
echo "wrote $out/cluster_bench.md"
