#!/usr/bin/env bash
# Issue 8: outputs are written to a temporary name and renamed, so a killed bake never leaves a torn
# .pprt or PLY under the final name; SIGINT/SIGTERM cancel cleanly (exit 130, no output).
#  1. SIGKILL while the transport is being written (polling for T.pprt.tmp.*): T.pprt is absent
#     (or, if the rename won the race, complete).
#  2. SIGKILL at several delays through a bake with a radiance PLY: whatever exists under a final
#     name is a complete file (`pprt relight` reads the .pprt, `pprt bake` reads the PLY back).
#  3. SIGKILL of a progressive bake: every per-level file left is complete.
#  4. SIGINT and SIGTERM during the trace: exit status 130, no output, no temporary.
# Every check must have something to check: a bake that ended before its kill must have succeeded
# and written its outputs, and the same bake run to the end is checked too.
# The mesh: a bumpy sphere on a plane (10,867 vertices) the suite writes, or PPRT_CLI_MESH
# (tests/data/cli_signals.sh: the bunny's res2).
set -uo pipefail
pprt="$PPRT_BIN/pprt"
[ -x "$pprt" ] || { echo "FAIL: no pprt binary at $pprt"; exit 1; }
work=$(mktemp -d)
meshes=$(mktemp -d)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -KILL "$p" 2> /dev/null || true; done
  rm -rf "$work" "$meshes"
}
trap cleanup EXIT
cd "$work"
mesh="${PPRT_CLI_MESH:-}"
if [ -z "$mesh" ]; then
  mesh="$meshes/bumpy.ply"  # outside the folder whose every file is checked
  "${PPRT_TEST_MESH:?}" bumpy:5 "$mesh" --binary || { echo "FAIL: cannot write the test mesh"; exit 1; }
fi
[ -f "$mesh" ] || { echo "FAIL: missing $mesh"; exit 1; }

failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }

valid_pprt() { timeout 60 "$pprt" relight "$1" --env constant:1,1,1 -o check.ply -q > check.log 2>&1; local rc=$?; rm -f check.ply; return $rc; }
valid_ply() { timeout 60 "$pprt" bake "$1" --level 0 --bounces 0 -o check.pprt -q > check.log 2>&1; local rc=$?; rm -f check.pprt; return $rc; }

# Checks every final-name output in the folder, then empties it; counts the files checked.
checked=0
check_outputs() {  # check_outputs <what>
  local f
  for f in *.pprt; do
    [ -e "$f" ] || continue
    valid_pprt "$f" || { fail "$1: torn $f ($(cat check.log))"; }
    checked=$((checked + 1))
  done
  for f in *.ply; do
    [ -e "$f" ] || continue
    valid_ply "$f" || { fail "$1: torn $f ($(cat check.log))"; }
    checked=$((checked + 1))
  done
  rm -rf -- ./* 2> /dev/null || true
}

# 1. Killed while writing the transport.
"$pprt" bake "$mesh" --level 4 --bounces 2 -o T.pprt -q &
pid=$!
pids+=("$pid")
caught=0
for _ in $(seq 1 12000); do  # up to ~2 minutes
  if compgen -G "T.pprt.tmp.*" > /dev/null; then
    kill -KILL "$pid"
    caught=1
    break
  fi
  kill -0 "$pid" 2> /dev/null || break
  sleep 0.01
done
wait "$pid" 2> /dev/null
if [ $caught -eq 1 ]; then
  echo "cli_signals: killed while T.pprt.tmp.* was being written"
  if [ -e T.pprt ]; then
    valid_pprt T.pprt || fail "SIGKILL during the write left a torn T.pprt"
  fi
  # The killed writer's temporary is removed by the next write of T.pprt.
  "$pprt" bake "$mesh" --level 0 --bounces 1 -o T.pprt -q
  valid_pprt T.pprt || fail "the rerun after the SIGKILL wrote a bad T.pprt"
  if compgen -G "T.pprt.tmp.*" > /dev/null; then fail "the rerun left the killed write's temporary"; fi
else
  # The write was too quick to see: the finished file must be complete.
  [ -e T.pprt ] || fail "the bake neither wrote T.pprt nor was seen writing it"
fi
check_outputs "kill during write"

# 2. Killed at several points of a bake that also writes a radiance PLY. A bake that ended before
# its kill must have succeeded with both outputs; the last run is not killed and is checked too.
killed=0
for delay in 0.3 1 2 3 4 5 6 8 end; do
  "$pprt" bake "$mesh" --level 4 --bounces 2 -o T.pprt --env sky --radiance-out R.ply -q &
  pid=$!
  pids+=("$pid")
  if [ "$delay" = end ]; then
    wait "$pid"
    rc=$?
  else
    sleep "$delay"
    if kill -KILL "$pid" 2> /dev/null; then killed=$((killed + 1)); fi
    wait "$pid" 2> /dev/null
    rc=$?
  fi
  if [ $rc -ne 137 ]; then  # not killed: it finished on its own
    [ $rc -eq 0 ] || fail "bake (delay $delay) failed on its own with status $rc"
    [ -e T.pprt ] && [ -e R.ply ] || fail "bake (delay $delay) succeeded without writing T.pprt and R.ply"
  fi
  check_outputs "SIGKILL after ${delay}s"
done
[ $killed -ge 1 ] || fail "no bake was still running at its kill: the kills tested nothing"
[ $checked -ge 2 ] || fail "only $checked outputs were checked"

# 3. A progressive bake killed part-way: the per-level files present are complete.
"$pprt" bake "$mesh" --progressive --level 4 --bounces 2 -o P.pprt -q &
pid=$!
pids+=("$pid")
for _ in $(seq 1 12000); do
  if [ -e P.L3.pprt ] || ! kill -0 "$pid" 2> /dev/null; then break; fi
  sleep 0.01
done
kill -KILL "$pid" 2> /dev/null
wait "$pid" 2> /dev/null
ls P.L*.pprt > /dev/null 2>&1 || fail "progressive bake published no level before the kill"
check_outputs "progressive SIGKILL"

# 4. SIGINT / SIGTERM while tracing: a clean cancel.
for sig in INT TERM; do
  "$pprt" bake "$mesh" --level 5 --bounces 2 -o T.pprt --env sky --radiance-out R.ply 2> progress.log > /dev/null &
  pid=$!
  pids+=("$pid")
  for _ in $(seq 1 12000); do
    if grep -q "trace" progress.log 2> /dev/null || ! kill -0 "$pid" 2> /dev/null; then break; fi
    sleep 0.01
  done
  start=$(date +%s)
  kill -"$sig" "$pid" 2> /dev/null
  wait "$pid"
  rc=$?
  took=$(( $(date +%s) - start ))
  [ $rc -eq 130 ] || { fail "SIG$sig: exit status $rc, expected 130"; cat progress.log; }
  [ $took -le 20 ] || fail "SIG$sig: took ${took}s to cancel"
  grep -q "cancelled" progress.log || fail "SIG$sig: no 'cancelled' message"
  rm -f progress.log
  left=$(ls -A)
  [ -z "$left" ] || fail "SIG$sig left files behind: $left"
  rm -rf -- ./* 2> /dev/null || true
done

if [ $failures -ne 0 ]; then echo "cli_signals: $failures failures"; exit 1; fi
echo "cli_signals: all checks passed"
