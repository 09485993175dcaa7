#!/usr/bin/env bash
# A small version of issue 22's experiment on the emulated cluster (bench/netcluster.sh): V1, V2
# and auto, time to each level, one scene (the res2 bunny on a plane), P = 2 and 3 nodes, 100 Mbit/s
# and 1 Gbit/s links, each node 0.6 CPU (1 thread), zlib by --compress auto. Writes
# docs/bench/netcluster_modes.csv (one row per run and level; the last level's row also has the
# model's after-trace predictions and what auto chose) and prints it. Root; niced by the caller.
#   bench/netcluster_modes.sh [BUILD_DIR] [DATA_DIR]     (R=3: last level; MODES="v1 v2 auto")
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$here")
build=${1:-$root/build}
data=${2:-$root/../shared/data}
R=${R:-3}
cluster="$build/apps/pprt-cluster/pprt-cluster"
[ -x "$cluster" ] || { echo "no $cluster" >&2; exit 1; }
work=$(mktemp -d /tmp/netcluster_modes.XXXXXX)
trap 'rm -rf "$work"' EXIT
"$cluster" make-scene "bunny-plane:$data/meshes/bun_zipper_res2.ply" -o "$work/scene.ply" > /dev/null
out="$root/docs/bench/netcluster_modes.csv"
echo "scene,nodes,rate,mode,level,mode_run,ready_ms,after_trace_v1_ms,after_trace_v2_ms,actual_after_trace_ms" > "$work/csv"
for rate in 1gbit 100mbit; do
  for p in 2 3; do
    for mode in ${MODES:-v1 v2 auto}; do
      o="$work/$rate.$p.$mode"
      "$here/netcluster.sh" --nodes "$p" --rate "$rate" --cpus 0.6 -- "$cluster" "$work/scene.ply" --max-level "$R" \
        --bounces 8 --mode "$mode" --threads 1 -q -o "$o.pprt" > "$o.log" 2>&1 &
      job=$!
      # UCX's TCP transport can hang in MPI_Finalize (openucx/ucx#8738: a rank spins in
      # ucp_worker_progress flushing an endpoint whose peer is already in the PMI barrier). The
      # report is written (atomically) before it: 30 s after it appears, the job is ended.
      since="" hung=0
      while kill -0 "$job" 2> /dev/null; do
        [ -z "$since" ] && [ -f "$o.report.json" ] && since=$SECONDS
        if [ -n "$since" ] && [ $((SECONDS - since)) -gt 30 ]; then hung=1; kill -TERM "$job"; break; fi
        sleep 1
      done
      if ! wait "$job" && [ "$hung" = 0 ]; then tail -20 "$o.log"; exit 1; fi
      [ "$hung" = 1 ] && echo "$rate P=$p $mode: hung in MPI_Finalize after its report; ended" >&2
      python3 - "$o.report.json" "$p" "$rate" "$mode" >> "$work/csv" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
for L in j["levels"]:
    m = L.get("model", {})
    v1 = m.get("after_trace_v1", {}).get("after_trace_ms", "")
    v2 = m.get("after_trace_v2", {}).get("after_trace_ms", "")
    act = m.get("actual_after_trace_ms", "")
    print(f"bunny_res2_plane,{sys.argv[2]},{sys.argv[3]},{sys.argv[4]},{L['level']},{L['mode']},{L['ready_ms']:.1f},"
          f"{v1 if v1 == '' else round(v1, 1)},{v2 if v2 == '' else round(v2, 1)},{act if act == '' else round(act, 1)}")
PY
      echo "done: $rate P=$p $mode" >&2
    done
  done
done
{ echo "# bench/netcluster_modes.sh (R=$R): $(lscpu | sed -n 's/^Model name: *//p' | head -1), $(nproc) CPUs shared; $(date -u +%F)"; cat "$work/csv"; } > "$out"
cat "$out"
