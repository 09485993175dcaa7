#!/usr/bin/env bash
# pprt-cluster end to end under MPI (mpiexec -n 3, a small procedural scene, short runs for a
# 2-core machine): the result equals the single-node bake for v1, v2 and auto (and for any task
# order, tiny messages and blocks); the broadcast/zlib round trip; a failing worker (bad task,
# OpenCL error, hung, killed) ends the job with a message naming the rank, within a bounded time;
# --resume continues after the newest checkpoint (as the single node) and still equals the single-node bake.
set -euo pipefail
trap 'echo "cli_cluster.sh: failed at line $LINENO: $BASH_COMMAND" >&2' ERR
pprt="$PPRT_BIN/pprt"
cluster="${PPRT_BUILD_DIR:?}/apps/pprt-cluster/pprt-cluster"
# Registered only where pprt-cluster is built (tests/CMakeLists.txt); MPICH's mpiexec is a dependency.
if [ ! -x "$cluster" ]; then echo "FAIL: no pprt-cluster at $cluster"; exit 1; fi
if ! command -v mpiexec > /dev/null; then echo "FAIL: no mpiexec on PATH (scripts/install-deps.sh installs MPICH)"; exit 1; fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
fail() { echo "FAIL: $*"; exit 1; }
mpi() { timeout 120 mpiexec -n 3 "$cluster" "$@"; }
same() {  # same <a.pprt> <b.pprt>: max relative difference <= 1e-6
  "$cluster" compare "$1" "$2" --tolerance 1e-6 || fail "$1 differs from $2"
}

"$cluster" make-scene sphere-plane --detail 2 -o scene.ply
opts=(--max-level 2 --bounces 8 -q --heartbeat-timeout 20)
"$pprt" bake scene.ply --progressive --level 2 --bounces 8 -o ref.pprt -q

# Same answer as the single-node bake, every mode, every level; a shuffled task order for v2.
mpi scene.ply "${opts[@]}" --mode v1 -o v1.pprt
# zlib forced on (auto, the default, leaves it off where the link is faster than zlib, as here).
mpi scene.ply "${opts[@]}" --mode v1 --compress on -o v1z.pprt
mpi scene.ply "${opts[@]}" --mode v2 -o v2.pprt --shuffle-tasks 17
mpi scene.ply "${opts[@]}" --mode auto -o auto.pprt > /dev/null
# Other rank counts: 2 (one worker) and 4 (three workers; the 2 cores oversubscribed, tiny scene).
timeout 120 mpiexec -n 2 "$cluster" scene.ply "${opts[@]}" --mode v1 -o p2.pprt --shuffle-tasks 5
timeout 120 mpiexec -n 4 "$cluster" scene.ply "${opts[@]}" --mode v1 -o p4.pprt --shuffle-tasks 9
timeout 120 mpiexec -n 4 "$cluster" scene.ply "${opts[@]}" --mode v2 -o p4v2.pprt
grep -q '"compress": "on"' v1z.report.json || fail "v1z report does not say zlib was on"
python3 -c "import json; j=json.load(open('v1z.report.json')); assert sum(p['bcast']['sent_bytes'] < p['bcast']['raw_bytes'] for L in j['levels'] for p in L['passes'] if 'bcast' in p) > 0" \
  || fail "zlib on: no broadcast was compressed"
grep -q '"compress": "auto"' v1.report.json || fail "the default is not --compress auto"
for m in v1 v1z v2 auto p2 p4 p4v2; do
  same "$m.pprt" ref.pprt
  for r in 0 1 2; do same "$m.L$r.pprt" "ref.L$r.pprt"; done
done
# RGB albedo (three channels through every kernel and message).
"$pprt" bake scene.ply --progressive --level 2 --bounces 8 --albedo 0.8,0.6,0.4 -o rgbref.pprt -q
mpi scene.ply "${opts[@]}" --albedo 0.8,0.6,0.4 --mode v1 -o rgb.pprt
same rgb.pprt rgbref.pprt
test -s v1.timeline.csv && test -s v1.timeline.levels.csv || fail "no timeline"
test ! -e v1.timeline.png || fail "pprt-cluster drew the timeline itself (bench/plot_timeline.py does)"
"$PPRT_SOURCE_DIR/bench/plot_timeline.py" v1.timeline -o v1.timeline.png > /dev/null || fail "plot_timeline.py failed"
head -c 8 v1.timeline.png | od -An -tx1 | grep -q '89 50 4e 47 0d 0a 1a 0a' || fail "plot_timeline.py wrote no PNG"
if "$PPRT_SOURCE_DIR/bench/plot_timeline.py" no-such 2> plot.err; then fail "plot_timeline.py read a missing CSV"; fi
grep -q 'no-such.csv' plot.err || fail "plot_timeline.py's error does not name the file"
grep -q "^0,2,publish" v1.timeline.csv || fail "timeline lacks the master's publication"
grep -q ",ir," v1.timeline.csv || fail "V1 timeline lacks worker IR"
grep -q ",master-ir," v2.timeline.csv || fail "V2 timeline lacks master IR"
python3 -c "import json; j=json.load(open('auto.report.json')); m=j['levels'][-1]['model']; assert 'after_trace_v1' in m and 'forecast_v2' in m" \
  || fail "auto report lacks the model"

# auto prints its prediction and what happened.
mpi scene.ply --max-level 2 --bounces 8 --mode auto -o auto2.pprt > auto.log
grep -q "model: level 2 after its trace" auto.log || fail "auto printed no prediction"
grep -q "model: level 2 ran V" auto.log || fail "auto printed no outcome"

# Messages and broadcast blocks far smaller than the data: chunking everywhere, same answer.
mpi scene.ply "${opts[@]}" --mode v1 -o chunked.pprt --max-message 4096 --block-bytes 16384
same chunked.pprt ref.pprt

# The broadcast (zlib and raw) and chunked point-to-point round trip.
timeout 60 mpiexec -n 3 "$cluster" selftest-comm --bytes 2000000 | tee selftest.log
grep -q "identical on every rank" selftest.log || fail "broadcast round trip"

# Faults: the job ends, non-zero, naming rank 2 and the cause, well within the timeout.
expect_fault() {  # expect_fault <log> <text...> -- <pprt-cluster args>
  local log="$1"; shift
  local want=()
  while [ "$1" != "--" ]; do want+=("$1"); shift; done
  shift
  local t0=$SECONDS
  if timeout 90 mpiexec -n 3 "$cluster" "$@" > "$log" 2>&1; then fail "succeeded despite a fault: $*"; fi
  local dt=$((SECONDS - t0))
  [ "$dt" -lt 60 ] || fail "took ${dt}s to end: $*"
  for w in "${want[@]}"; do grep -q -- "$w" "$log" || { cat "$log"; fail "message lacks '$w': $*"; }; done
}
expect_fault error.log "rank 2" "injected fault: bad task" -- scene.ply "${opts[@]}" --mode v2 -o fault.pprt \
  --inject-fault rank=2,kind=error,level=2
expect_fault opencl.log "rank 2" "CL_INVALID_VALUE" -- scene.ply "${opts[@]}" --mode v1 -o opencl.pprt \
  --inject-fault rank=2,kind=opencl,level=1
expect_fault hang.log "rank 2" "stopped responding" -- scene.ply --max-level 2 --bounces 8 -q --heartbeat-timeout 3 \
  --mode v2 -o hang.pprt --inject-fault rank=2,kind=hang,level=1
# Killed (SIGKILL): mpiexec (hydra) ends the whole job at once and names a PID only (not always the
# one that died first); the rank's keeper process names it first. The roster every run prints on
# stderr maps the keeper's report to the rank's process. (A rank that hangs: the master names it.)
# (In its own folder: the master is killed mid-flight, possibly in the middle of writing a level.)
mkdir kill && cd kill
expect_fault kill.log "rank 2 (pid" "was killed by signal 9" -- ../scene.ply --max-level 2 --bounces 8 -q --mode v2 \
  -o kill.pprt --inject-fault rank=2,kind=kill,level=1
dead=$(sed -n 's/.*rank 2 (pid \([0-9]*\) on .*killed by signal.*/\1/p' kill.log | head -1)
[ -n "$dead" ] && grep -q "ranks .*2: pid $dead@" kill.log || { cat kill.log; fail "the roster does not map pid $dead to rank 2"; }
if grep "was killed by signal" kill.log | grep -qv "rank 2 "; then cat kill.log; fail "a rank other than 2 was reported killed"; fi
# Whatever levels the killed job wrote are whole and right, and --resume finishes the bake.
test ! -e kill.pprt || fail "the killed run left a final output"
for f in kill.L*.pprt; do
  [ -e "$f" ] || continue
  same "$f" "../ref.${f#kill.}"
done
mpi ../scene.ply "${opts[@]}" --mode v2 -o kill.pprt --resume
same kill.pprt ../ref.pprt
# A level file the master was writing when it was killed is a stale temporary; the rerun removes it.
if ls | grep -q '\.tmp\.'; then ls; fail "the resumed run left the killed run's temporary files"; fi
cd ..
# The failed bad-task run left levels 0 and 1, intact, and their checkpoints (the single node's
# scheme: the output's name + .L{r}.ckpt); --resume continues after level 1's, reusing its rays,
# with the same answer, and removes the checkpoints once complete.
test -s fault.L0.pprt && test -s fault.L1.pprt || fail "completed levels were not kept"
test -s fault.pprt.L0.ckpt && test -s fault.pprt.L1.ckpt || { ls; fail "completed levels were not checkpointed"; }
test ! -e fault.pprt || fail "a failed run left a final output"
same fault.L1.pprt ref.L1.pprt
mpi scene.ply "${opts[@]}" --mode v2 -o fault.pprt --resume
same fault.pprt ref.pprt
grep -q '"resumed_from_level": 1' fault.report.json || fail "resume did not start after level 1"
python3 -c "
import json
a = json.load(open('fault.report.json'))['levels']; b = json.load(open('v2.report.json'))['levels']
assert [L['level'] for L in a] == [2], [L['level'] for L in a]
assert b[2]['rays_reused'] > 0 and a[0]['rays_reused'] == b[2]['rays_reused'], (a[0]['rays_reused'], b[2]['rays_reused'])
assert a[0]['rays_traced'] == b[2]['rays_traced']" || fail "the resumed level 2 did not reuse level 1's checkpointed rays"
if ls | grep -q '^fault\.pprt\..*\.ckpt'; then ls; fail "checkpoints left after the resumed run completed"; fi
if ls | grep -q '^v[12]z*\.pprt\..*\.ckpt'; then ls; fail "checkpoints left after a complete run"; fi
# A --resume after a complete run: nothing to do, the output unchanged.
mpi scene.ply --max-level 2 --bounces 8 --heartbeat-timeout 20 --mode v2 -o fault.pprt --resume > again.log
grep -q "nothing to do" again.log || { cat again.log; fail "a resume after a complete run did work"; }
same fault.pprt ref.pprt
if ls | grep -q '\.tmp'; then fail "a temporary file was left behind"; fi
echo "cli_cluster: all checks passed"
