#!/usr/bin/env bash
# pprt compress and pprt bake --compress-*: compact files (version 2), relighting from them, the
# error falling as more coefficients are kept, and bad input: a clear message, no output left behind.
set -euo pipefail
trap 'echo "cli_compress.sh: failed at line $LINENO: $BASH_COMMAND" >&2' ERR
pprt="$PPRT_BIN/pprt"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"

fail() { echo "FAIL: $*"; exit 1; }
version() { od -An -tu4 -j8 -N4 "$1" | tr -d ' '; }

"${PPRT_TEST_MESH:?}" bumpy:2 mesh.ply
env="${PPRT_SOURCE_DIR:?}/tests/corpus/good/latlong.hdr"
"$pprt" bake mesh.ply --level 3 --bounces 2 -o T.pprt -q
[ "$(version T.pprt)" = 1 ] || fail "a dense file is not version 1"
"$pprt" relight T.pprt --env "$env" -o dense.ply -q

for keep in 12 96 384; do
  "$pprt" compress T.pprt --keep "$keep" -o "T$keep.pprt" > "compress$keep.log"
  grep -q "coefficients kept per vertex and channel of 384" "compress$keep.log" || fail "no summary for --keep $keep"
  [ "$(version "T$keep.pprt")" = 2 ] || fail "a compact file is not version 2"
  "$pprt" relight "T$keep.pprt" --env "$env" -o "r$keep.ply" -q
done
[ "$(stat -c %s T12.pprt)" -lt "$(stat -c %s T96.pprt)" ] || fail "keeping fewer coefficients did not make a smaller file"
"$pprt" compress T.pprt --error 0.01 -o Terr.pprt -q
[ "$(version Terr.pprt)" = 2 ] || fail "--error wrote no compact file"

# Relative RMSE of each compact relight against the dense one: falling with K, and only 16-bit
# rounding left when every coefficient is kept.
python3 - <<'PY' || fail "relight errors"
import math, struct
def rgb(path):
    data = open(path, "rb").read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    n = int(next(l for l in data[:end].decode().splitlines() if l.startswith("element vertex")).split()[2])
    v = struct.unpack_from("<%df" % (9 * n), data, end)
    return [x for i in range(n) for x in v[9 * i + 3 : 9 * i + 6]]
ref = rgb("dense.ply")
def err(k):
    got = rgb(f"r{k}.ply")
    return math.sqrt(sum((a - b) ** 2 for a, b in zip(got, ref)) / sum(b * b for b in ref))
e = {k: err(k) for k in (12, 96, 384)}
print("relative RMSE against dense:", e)
assert e[12] > e[96] > e[384], e
assert e[384] < 1e-3, e
PY
# Progressive, every level compact.
"$pprt" bake mesh.ply --level 3 --bounces 2 --progressive --compress-keep 24 -o P.pprt --env "$env" \
  --radiance-out rad.ply > progressive.log
for r in 0 1 2 3; do
  [ "$(version "P.L$r.pprt")" = 2 ] || fail "level $r is not compact"
  test -s "rad.L$r.ply" || fail "no radiance for level $r"
done
grep -q "compact: " progressive.log || fail "the bake did not report the compact size"

# Bad input.
if "$pprt" compress T.pprt -o none.pprt 2> err.txt; then fail "compress without a budget succeeded"; fi
grep -q "give --keep K or --error E" err.txt || fail "no message for a missing budget: $(cat err.txt)"
if "$pprt" compress T.pprt --keep 12 --error 0.1 -o none.pprt 2> err.txt; then fail "two budgets accepted"; fi
if "$pprt" compress T.pprt --keep 385 -o none.pprt 2> err.txt; then fail "--keep past the cells accepted"; fi
grep -q "keep must be in 1..384" err.txt || fail "no message for --keep 385: $(cat err.txt)"
if "$pprt" compress missing.pprt --keep 4 -o none.pprt 2> err.txt; then fail "a missing input succeeded"; fi
grep -q "missing.pprt" err.txt || fail "the message does not name the file: $(cat err.txt)"
head -c 1000 T96.pprt > cut.pprt
if "$pprt" relight cut.pprt --env "$env" -o none.ply 2> err.txt; then fail "a cut compact file was read"; fi
grep -q "cut.pprt" err.txt && grep -qi "truncated" err.txt || fail "no message for a cut file: $(cat err.txt)"
ls none.* 2> /dev/null && fail "a failed run left output behind"
echo "cli_compress.sh: ok"
