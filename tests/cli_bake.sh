#!/usr/bin/env bash
# End to end through the CLI: bake + relight a mesh, the report, progressive per-level files, and
# bad input: a clear message naming the file, a non-zero exit, and no output left behind.
# The mesh is one the suite writes (a bumpy sphere on a plane, tests/make_mesh.cpp) lit by a cross
# written by tests/make_corpus.py; tests/data/cli_bake.sh runs the same checks on the bunny and a
# real probe through PPRT_CLI_MESH and PPRT_CLI_ENV.
set -euo pipefail
trap 'echo "cli_bake.sh: failed at line $LINENO: $BASH_COMMAND" >&2' ERR
pprt="$PPRT_BIN/pprt"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"

fail() { echo "FAIL: $*"; exit 1; }

mesh="${PPRT_CLI_MESH:-}"
if [ -z "$mesh" ]; then
  mesh="$work/bumpy.ply"
  "${PPRT_TEST_MESH:?}" bumpy:2 "$mesh"
fi
env="${PPRT_CLI_ENV:-${PPRT_SOURCE_DIR:?}/tests/corpus/good/latlong.hdr}"
vertices=$(grep -a -m1 '^element vertex' "$mesh" | awk '{print $3}')
[ -n "$vertices" ] || fail "cannot read the vertex count of $mesh"

# One level, relit under a map.
"$pprt" bake "$mesh" --level 2 --bounces 2 -o T.pprt --env "$env" \
  --radiance-out radiance.ply --report report.json > bake.log
grep -q "vertices" bake.log || fail "no report printed"
grep -q "rays traced" bake.log || fail "no ray count in the report"
grep -q "energy per bounce" bake.log || fail "no energies in the report"
grep -q "peak RSS" bake.log || fail "no peak memory in the report"
test -s T.pprt || fail "no transport written"
head -c 200 radiance.ply | grep -q "property float red" || fail "radiance PLY lacks red"
head -c 400 radiance.ply | grep -q "property float nx" || fail "radiance PLY lacks nx"
head -c 200 radiance.ply | grep -q "element vertex $vertices\$" || fail "radiance PLY vertex count (want $vertices)"
python3 -c "import json,sys; r=json.load(open('report.json')); assert r['levels'][0]['cells']==96" || fail "JSON report"
python3 -c "import json; o=json.load(open('report.json'))['options']; assert o['skip_grey'] and o['adaptive']" ||
  fail "the skips are not on by default"

# The measurement flags (pprt_tools.h's switches) reach the bake.
"$pprt" bake "$mesh" --level 0 --bounces 2 -o M.pprt --no-skip-grey --no-adaptive --report measure.json -q
python3 -c "
import json; r = json.load(open('measure.json')); o = r['options']
assert not o['skip_grey'] and not o['adaptive'] and o['skip_horizon'], o" || fail "--no-skip-grey/--no-adaptive ignored"

# relight from the saved transport gives a PLY too.
"$pprt" relight T.pprt --env constant:1,1,1 -o white.ply -q
test -s white.ply || fail "relight wrote nothing"

# Progressive: one file per level, atomically named.
"$pprt" bake "$mesh" --progressive --level 2 --bounces 1 -o P.pprt --env sky -q
for r in 0 1 2; do test -s "P.L$r.pprt" || fail "missing P.L$r.pprt"; test -s "radiance.L$r.ply" || fail "missing radiance.L$r.ply"; done

# Bad input: each gives a message naming the file and leaves no output.
expect_error() {  # expect_error <substring of the message> <command...>
  local want="$1"; shift
  rm -f out.pprt out.ply
  if "$@" > err.log 2>&1; then fail "succeeded: $*"; fi
  grep -q -- "$want" err.log || { cat err.log; fail "message lacks '$want': $*"; }
  test ! -e out.pprt || fail "left out.pprt behind: $*"
  test ! -e out.ply || fail "left out.ply behind: $*"
  if ls | grep -q '\.tmp\.'; then fail "left a temporary file: $*"; fi
}
expect_error "missing.ply" "$pprt" bake missing.ply -o out.pprt
printf 'ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n' > nan.ply
expect_error "nan.ply" "$pprt" bake nan.ply -o out.pprt
printf 'ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n' > range.ply
expect_error "range.ply" "$pprt" bake range.ply -o out.pprt
printf 'ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n' > noface.ply
expect_error "noface.ply" "$pprt" bake noface.ply -o out.pprt
expect_error "nothere.exr" "$pprt" bake "$mesh" --level 0 -o out.pprt --env nothere.exr
echo "this is not an image" > notexr.exr
expect_error "notexr.exr" "$pprt" relight T.pprt --env notexr.exr -o out.ply
python3 - <<'PY'
import struct
w, h = 8, 4
vals = [1.0] * (w * h * 3)
vals[5] = float('nan')
with open('nan.pfm', 'wb') as f:
    f.write(b'PF\n%d %d\n-1.0\n' % (w, h))
    f.write(struct.pack('<%df' % len(vals), *vals))
PY
expect_error "nan.pfm" "$pprt" relight T.pprt --env nan.pfm -o out.ply
cp T.pprt corrupt.pprt
python3 -c "
import os
f = open('corrupt.pprt', 'r+b'); n = os.path.getsize('corrupt.pprt'); f.seek(n // 2); b = f.read(1); f.seek(n // 2); f.write(bytes([b[0] ^ 0x40])); f.close()"
expect_error "corrupt.pprt" "$pprt" relight corrupt.pprt --env sky -o out.ply
echo "cli_bake: all checks passed"
