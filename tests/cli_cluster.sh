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
# v1 and v2 run with an MPI shim preloaded that counts MPI calls made from a helper thread: none
# may be (pprt-cluster asks for MPI_THREAD_FUNNELED).
shim="$PPRT_BUILD_DIR/tests/libpprt_mpi_thread_check.so"
[ -f "$shim" ] || fail "no $shim (built with pprt-cluster)"
funneled() {  # funneled <log>: every rank made MPI calls, none from a helper thread
  [ "$(grep -c '^mpi-thread-check: rank [0-9]*: [1-9][0-9]* calls, ' "$1")" = 3 ] || { cat "$1"; fail "$1: the shim did not report 3 ranks"; }
  if grep '^mpi-thread-check:' "$1" | grep -v ' 0 from other threads'; then fail "MPI called from a helper thread ($1)"; fi
}
timeout 120 mpiexec -n 3 -genv LD_PRELOAD "$shim" "$cluster" scene.ply "${opts[@]}" --mode v1 -o v1.pprt 2> v1.mpi.log
funneled v1.mpi.log
# zlib forced on (auto, the default, leaves it off where the link is faster than zlib, as here).
mpi scene.ply "${opts[@]}" --mode v1 --compress on -o v1z.pprt
timeout 120 mpiexec -n 3 -genv LD_PRELOAD "$shim" "$cluster" scene.ply "${opts[@]}" --mode v2 -o v2.pprt \
  --shuffle-tasks 17 2> v2.mpi.log
funneled v2.mpi.log
mpi scene.ply "${opts[@]}" --mode auto -o auto.pprt > /dev/null
# Other rank counts: 2 (one worker) and 4 (three workers; the 2 cores oversubscribed, tiny scene).
# P = 2 bound to a core each where there are 2: the thread budget comes from the node's masks.
cores=$(nproc)
bind=()
[ "$cores" -ge 2 ] && bind=(-bind-to core:$((cores / 2)))
timeout 120 mpiexec -n 2 "${bind[@]}" "$cluster" scene.ply "${opts[@]}" --mode v1 -o p2.pprt --shuffle-tasks 5
python3 -c "
import json, sys
j = json.load(open('p2.report.json')); cores = int(sys.argv[1]); bound = cores >= 2
want = cores // 2 if bound else 1
assert j['threads_per_rank'] == want and j['node_cpus'] == (2 * (cores // 2) if bound else cores), (j['threads_per_rank'], j['node_cpus'], want)
" "$cores" || fail "P = 2 (bound: ${bind[*]}): wrong threads per rank or node CPUs"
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

# Every rank's clock starts at the barrier before loading, P = 1 as P >= 2: with loading slowed by
# 1.5 s, level 0 is ready after it in both (timed from after loading, P = 1 was not).
for p in 1 3; do
  timeout 120 mpiexec -n $p "$cluster" scene.ply --max-level 0 --bounces 2 -q --mode v2 --test-load-delay-ms 1500 \
    -o slow$p.pprt
  python3 -c "
import json, sys
j = json.load(open(sys.argv[1]))
assert j['time_origin'].startswith('start barrier'), j.get('time_origin')
pub = j['publications'][0]['ms']; lvl = j['levels'][0]['published_ms']
assert pub >= 1500 and lvl >= 1500 and abs(pub - lvl) < 1, (pub, lvl)
" slow$p.report.json || fail "P = $p: level 0 was not timed from before loading"
done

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
