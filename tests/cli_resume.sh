#!/usr/bin/env bash
# A progressive bake killed with a real signal mid-way resumes from its last completed level and
# ends with the same result as an uninterrupted bake; no torn file is ever left under a final name.
# The mesh: a bumpy sphere on a plane (10,867 vertices) the suite writes, or PPRT_CLI_MESH
# (tests/data/cli_resume.sh: the bunny's res2).
set -euo pipefail
trap 'echo "cli_resume.sh: failed at line $LINENO: $BASH_COMMAND" >&2' ERR
pprt="$PPRT_BIN/pprt"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
fail() { echo "FAIL: $*"; exit 1; }
mesh="${PPRT_CLI_MESH:-}"
if [ -z "$mesh" ]; then
  mesh="$work/bumpy.ply"
  "${PPRT_TEST_MESH:?}" bumpy:5 "$mesh" --binary
fi

# Reference: an uninterrupted progressive bake.
"$pprt" bake "$mesh" --progressive --level 4 --bounces 2 -o ref.pprt -q
"$pprt" relight ref.pprt --env constant:1,1,1 -o ref.ply -q

# Kill a bake (SIGKILL: no chance to clean up) once level 2 has been published. Its checkpoint
# is written right after the publication, so the resume starts after level 1 or 2.
"$pprt" bake "$mesh" --progressive --level 4 --bounces 2 -o T.pprt -q &
pid=$!
for _ in $(seq 1 600); do
  [ -e T.L2.pprt ] && break
  kill -0 "$pid" 2>/dev/null || break
  sleep 0.05
done
kill -KILL "$pid" 2>/dev/null || true
wait "$pid" 2>/dev/null || true
[ -e T.L2.pprt ] || fail "level 2 was never published"
[ -e T.pprt ] && fail "the final output exists although the bake was killed"
# Whatever was published is complete and valid.
for f in T.L*.pprt; do "$pprt" relight "$f" --env constant:1,1,1 -o /dev/null -q || fail "$f is torn"; done
ls *.ckpt > /dev/null 2>&1 || fail "no checkpoint left to resume from"

"$pprt" bake "$mesh" --progressive --level 4 --bounces 2 -o T.pprt --resume --report report.json > resume.log 2>&1
python3 -c "import json; r = json.load(open('report.json')); assert r['resumed_from_level'] >= 1, r['resumed_from_level']" \
  || fail "did not resume from a checkpoint"
"$pprt" relight T.pprt --env constant:1,1,1 -o resumed.ply -q
cmp -s ref.ply resumed.ply || fail "resumed result differs from the uninterrupted one"
ls *.ckpt > /dev/null 2>&1 && fail "checkpoints left after completion"
echo "cli_resume: all checks passed"
