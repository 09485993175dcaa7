#!/usr/bin/env bash
# pprt export --sh end to end: the transfer file and its sidecar (sizes, fields, byte order), the
# environment's SH, and bad input: a clear message, a non-zero exit, and no output left behind.
set -euo pipefail
trap 'echo "cli_export.sh: failed at line $LINENO: $BASH_COMMAND" >&2' ERR
pprt="$PPRT_BIN/pprt"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"

fail() { echo "FAIL: $*"; exit 1; }

"${PPRT_TEST_MESH:?}" bumpy:1 bumpy.ply
vertices=$(grep -a -m1 '^element vertex' bumpy.ply | awk '{print $3}')
"$pprt" bake bumpy.ply --level 1 --bounces 1 -o T.pprt -q

# Order 4 with a constant environment: 16 coefficients, RGB, float32 little-endian, [vertex][i][rgb].
"$pprt" export T.pprt --sh 4 -o out/sh --env constant:1,2,3 > export.log 2>&1 && fail "wrote into a missing folder"
grep -q "out/sh" export.log || { cat export.log; fail "the missing folder's error does not name the file"; }
test ! -e out || fail "left output behind"
mkdir out
"$pprt" export T.pprt --sh 4 -o out/sh --env constant:1,2,3 > export.log
grep -q "wrote out/sh.bin" export.log || fail "no report of the files written"
V="$vertices" python3 - <<'PY' || fail "sidecar or data"
import json, math, os, struct
V = int(os.environ["V"])
j = json.load(open("out/sh.json"))
assert j["format"] == "pprt-sh-transfer" and j["version"] == 1, j
assert j["vertices"] == V and j["order"] == 4 and j["coefficients"] == 16 and j["channels"] == 3, j
d = j["data"]
assert d["file"] == "sh.bin" and d["dtype"] == "float32" and d["byte_order"] == "little" and d["offset"] == 0, d
assert d["shape"] == [V, 16, 3] and d["layout"] == "[vertex][coefficient][rgb]", d
assert d["bytes"] == V * 16 * 3 * 4 == os.path.getsize("out/sh.bin"), (d, os.path.getsize("out/sh.bin"))
assert "l*l + l + m" in j["basis"]["index"] and "+Y" in j["basis"]["frame"], j["basis"]
assert j["transport"]["level"] == 1 and j["transport"]["cells"] == 24, j["transport"]
t = struct.unpack("<%df" % (V * 48), open("out/sh.bin", "rb").read())
assert all(math.isfinite(x) for x in t)
# a grey bake: three equal channels; band 0 of a lit vertex is positive
assert all(t[k] == t[k + 1] == t[k + 2] for k in range(0, len(t), 3))
assert max(t[v * 48] for v in range(V)) > 0
e = json.load(open("out/sh.env.json"))
assert e["format"] == "pprt-sh-environment" and e["data"]["shape"] == [16, 3] and e["data"]["file"] == "sh.env.bin", e
assert os.path.getsize("out/sh.env.bin") == 16 * 3 * 4
l = struct.unpack("<48f", open("out/sh.env.bin", "rb").read())
s = math.sqrt(4 * math.pi)  # a constant sky: L sqrt(4 pi) in coefficient 0, nothing else
assert all(abs(l[c] - (c + 1) * s) < 1e-5 * s for c in range(3)) and not any(l[3:]), l
assert [round(x, 5) for x in e["values"][0]] == [round(x, 5) for x in l[:3]], e["values"][0]
PY

# Order 10 without an environment: 100 coefficients, no environment files.
"$pprt" export T.pprt --sh 10 -o o10 -q
test "$(stat -c %s o10.bin)" -eq $((vertices * 100 * 3 * 4)) || fail "order-10 size"
test ! -e o10.env.json || fail "wrote an environment without --env"

# Bad input: a message naming the problem, a non-zero exit, no output.
expect_error() {  # expect_error <substring of the message> <command...>
  local want="$1"; shift
  rm -f bad.bin bad.json bad.env.bin bad.env.json
  if "$@" > err.log 2>&1; then fail "succeeded: $*"; fi
  grep -q -- "$want" err.log || { cat err.log; fail "message lacks '$want': $*"; }
  for f in bad.bin bad.json bad.env.bin bad.env.json; do test ! -e "$f" || fail "left $f behind: $*"; done
  if ls | grep -q '\.tmp\.'; then fail "left a temporary file: $*"; fi
}
expect_error "--sh: Value 1 not in range" "$pprt" export T.pprt --sh 1 -o bad
expect_error "--sh: Value 11 not in range" "$pprt" export T.pprt --sh 11 -o bad
expect_error "--sh is required" "$pprt" export T.pprt -o bad
expect_error "missing.pprt" "$pprt" export missing.pprt --sh 3 -o bad
head -c 100 T.pprt > short.pprt
expect_error "short.pprt" "$pprt" export short.pprt --sh 3 -o bad
expect_error "nothere.exr" "$pprt" export T.pprt --sh 3 -o bad --env nothere.exr
echo "cli_export: all checks passed"
