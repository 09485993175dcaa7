#!/usr/bin/env bash
# Issue 8: the whole corpus of bad inputs (tests/corpus, see tests/make_corpus.py) through the CLI.
# Every case must: exit non-zero but not by a signal or the 30 s timeout (no crash, no hang), print
# "pprt: error:" with the file's path, and leave no output file and no *.tmp.* file behind.
# Meshes go through `pprt bake`, environment maps through `pprt relight` and `pprt bake --env`
# (which must fail before baking), .pprt files through `pprt relight`. The good/ controls succeed.
set -uo pipefail
pprt="$PPRT_BIN/pprt"
src="${PPRT_SOURCE_DIR:?PPRT_SOURCE_DIR must point at the source tree}"
corpus="$src/tests/corpus"
[ -x "$pprt" ] || { echo "FAIL: no pprt binary at $pprt"; exit 1; }
work=$(mktemp -d)
meshes=$(mktemp -d)  # inputs made here, outside the folder checked for leftovers
trap 'rm -rf "$work" "$meshes"' EXIT
cd "$work"

failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }

leftovers() {  # any output or temporary left in the working folder
  ls -A | grep -v '^err\.log$' || true
}

# expect_failure <path that the message must name> <expected substring or ""> <command...>
expect_failure() {
  local path="$1" want="$2"; shift 2
  timeout 30 "$@" > err.log 2>&1
  local rc=$?
  if [ $rc -eq 0 ]; then fail "succeeded: $*"; return; fi
  if [ $rc -eq 124 ]; then fail "timed out (hang): $*"; return; fi
  if [ $rc -eq 126 ] || [ $rc -eq 127 ]; then fail "could not run: $*"; return; fi
  if [ $rc -ge 128 ]; then fail "killed by signal $((rc - 128)) (crash): $*"; cat err.log; return; fi
  grep -q "pprt: error:" err.log || { fail "no 'pprt: error:' message: $*"; cat err.log; }
  grep -qF -- "$path" err.log || { fail "message does not name $path: $*"; cat err.log; }
  if [ -n "$want" ] && ! grep -qiF -- "$want" err.log; then fail "message lacks '$want': $*"; cat err.log; fi
  local left
  left=$(leftovers)
  if [ -n "$left" ]; then fail "left files behind ($left): $*"; fi
  # A clean slate for the next case, whatever happened.
  find . -mindepth 1 -maxdepth 1 ! -name err.log -exec rm -rf {} +
}

# The committed corpus is what the generator writes.
if command -v python3 > /dev/null; then
  python3 "$src/tests/make_corpus.py" "$work/regenerated" > /dev/null || fail "tests/make_corpus.py failed"
  diff -r "$corpus" "$work/regenerated" > /dev/null || fail "tests/corpus differs from what tests/make_corpus.py writes"
  rm -rf "$work/regenerated"
fi

# The controls: the same commands succeed on the good files.
timeout 30 "$pprt" bake "$corpus/good/tet.ply" --level 0 --bounces 1 -o good.pprt -q || fail "good mesh did not bake"
test -s good.pprt || fail "good mesh: no output"
for env in latlong.exr latlong.hdr latlong.pfm; do
  timeout 30 "$pprt" relight "$corpus/good/tri.pprt" --env "$corpus/good/$env" -o good.ply -q || fail "good $env did not relight"
  test -s good.ply || fail "good $env: no output"
  rm -f good.ply
done
rm -f good.pprt
if [ -n "$(leftovers)" ]; then fail "controls left files behind: $(leftovers)"; fi

n=0
while IFS=$'\t' read -r kind rel want; do
  case "$kind" in ''|'#'*) continue ;; esac
  file="$corpus/$rel"
  n=$((n + 1))
  case "$kind" in
    mesh)
      expect_failure "$file" "$want" "$pprt" bake "$file" --level 0 --bounces 1 -o out.pprt -q
      ;;
    env)
      expect_failure "$file" "$want" "$pprt" relight "$corpus/good/tri.pprt" --env "$file" -o out.ply -q
      expect_failure "$file" "$want" "$pprt" bake "$corpus/good/tet.ply" --level 0 --env "$file" -o out.pprt \
        --radiance-out out.ply -q
      ;;
    pprt)
      expect_failure "$file" "$want" "$pprt" relight "$file" --env constant:1,1,1 -o out.ply -q
      ;;
    *) fail "unknown kind '$kind' in MANIFEST" ;;
  esac
done < "$corpus/MANIFEST"

[ $n -ge 100 ] || fail "only $n corpus cases"

# Resource limits: a bake above --max-memory is refused up front with its estimate, and writes nothing.
"${PPRT_TEST_MESH:?}" bumpy:2 "$meshes/bumpy.ply" || fail "cannot write the test mesh"
expect_failure "" "MiB, above the budget" "$pprt" bake "$meshes/bumpy.ply" \
  --level 4 --max-memory 0.001 -o out.pprt --env sky --radiance-out out.ply -q
if [ $failures -ne 0 ]; then echo "cli_corpus: $failures failures over $n cases"; exit 1; fi
echo "cli_corpus: all $n corpus cases failed cleanly"
