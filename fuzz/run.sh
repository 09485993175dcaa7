#!/usr/bin/env bash
# Builds the libFuzzer harnesses (clang, -fsanitize=fuzzer,address,undefined, against the library's
# loader sources) and runs each for a bounded time.
#
#   fuzz/run.sh [SECONDS] [mesh|env|pprt ...]     (default: 60 s each, all three)
#
# Harnesses: fuzz_mesh (loadScene: PLY/OBJ/OFF/STL, first byte picks the extension), fuzz_env
# (loadEnvironment: EXR/HDR/PFM, plus the level-1 projection), fuzz_pprt (readTransportFile, with a
# checksum-fixing second pass). Seeds: tests/corpus (bad and good files) and the small files of the
# shared data (PPRT_DATA_DIR, default ../shared/data). Work corpus, crashes and logs: build-fuzz/.
# A crash is saved as build-fuzz/artifacts/<name>/crash-*; minimise it (fuzz_<name> -minimize_crash=1)
# and keep it as tests/corpus/crashes/<kind>/<name> (kind mesh, env or pprt; a mesh input loses its
# first byte and gets the extension that byte picked), then run tests/make_corpus.py to list it in
# MANIFEST, and fix the loader. Exit status: 0 when no fuzzer found anything. FUZZ_CXX: the compiler.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
seconds="${1:-60}"
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(mesh env pprt)
data="${PPRT_DATA_DIR:-$(cd .. && pwd)/shared/data}"
out="$root/build-fuzz"

# clang with the fuzzer runtime (Debian: clang-14, libclang-rt-14-dev).
find_cxx() {
  for c in "${FUZZ_CXX:-}" clang++-14 clang++; do
    [ -n "$c" ] && command -v "$c" >/dev/null 2>&1 && { echo "$c"; return; }
  done
}
CXX=$(find_cxx || true)
if [ -z "$CXX" ] || ! echo 'extern "C" int LLVMFuzzerTestOneInput(const unsigned char*, unsigned long) { return 0; }' |
    "$CXX" -x c++ -fsanitize=fuzzer - -o /dev/null 2>/dev/null; then
  echo "fuzz: installing clang-14 and libclang-rt-14-dev"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends clang-14 libclang-rt-14-dev
  CXX=clang++-14
fi

# ---- build ------------------------------------------------------------------------------------
mkdir -p "$out/obj" "$out/include/pprt"
version=$(sed -n 's/^project(pprt VERSION \([0-9.]*\).*/\1/p' CMakeLists.txt)
IFS=. read -r vmaj vmin vpat <<< "${version:-0.0.0}"
cat > "$out/include/pprt/pprt_version.h.new" <<H
#ifndef PPRT_PPRT_VERSION_H
#define PPRT_PPRT_VERSION_H
#define PPRT_VERSION_MAJOR $vmaj
#define PPRT_VERSION_MINOR $vmin
#define PPRT_VERSION_PATCH $vpat
#define PPRT_VERSION_STRING "$version"
#endif
H
cmp -s "$out/include/pprt/pprt_version.h.new" "$out/include/pprt/pprt_version.h" ||
  mv "$out/include/pprt/pprt_version.h.new" "$out/include/pprt/pprt_version.h"
rm -f "$out/include/pprt/pprt_version.h.new"

SAN="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
CXXFLAGS="-std=c++17 -O1 -g $SAN -Ilib -Iinclude -I$out/include -Ikernels -DCL_TARGET_OPENCL_VERSION=120
  $(pkg-config --cflags OpenEXR stb zlib)"
declare -A SOURCES=(
  [mesh]="lib/scene/scene.cpp"
  [env]="lib/envmap/layout.cpp lib/envmap/load.cpp lib/envmap/project.cpp lib/envmap/sky.cpp lib/sphere/cells.cpp"
  [pprt]="lib/io/pprt_file.cpp"
)
declare -A LIBS=(
  [mesh]="-lOpenMeshCore"
  [env]="$(pkg-config --libs OpenEXR stb)"
  [pprt]="$(pkg-config --libs zlib)"
)
compile() {  # compile <source> <object>: only when the source or a header changed
  local src="$1" obj="$2"
  if [ ! -f "$obj" ] || [ -n "$(find "$src" lib include fuzz -newer "$obj" \( -name '*.h' -o -name '*.cpp' \) -print -quit)" ]; then
    echo "fuzz: compiling $src"
    # shellcheck disable=SC2086
    "$CXX" $CXXFLAGS -fsanitize=fuzzer-no-link -c "$src" -o "$obj"
  fi
}
for t in "${targets[@]}"; do
  [ -n "${SOURCES[$t]:-}" ] || { echo "fuzz: unknown target '$t' (mesh, env, pprt)"; exit 2; }
  objs=()
  for s in ${SOURCES[$t]} fuzz/fuzz_$t.cpp; do
    o="$out/obj/$(echo "$s" | tr '/' '_').o"
    compile "$s" "$o"
    objs+=("$o")
  done
  # shellcheck disable=SC2086
  "$CXX" -fsanitize=fuzzer $SAN "${objs[@]}" ${LIBS[$t]} -pthread -o "$out/fuzz_$t"
done

# ---- seeds ------------------------------------------------------------------------------------
# A seed folder per target, rebuilt every run from the corpus and the shared data's small files.
seed() {  # seed <target> <file> [prefix byte as octal escape]
  local t="$1" f="$2" p="${3:-}" name
  [ -f "$f" ] && [ "$(stat -c %s "$f")" -le 65536 ] || return 0
  name=$(echo "$f" | md5sum | cut -c1-12)
  if [ -n "$p" ]; then { printf "$p"; cat "$f"; } > "$out/seeds/$t/$name"; else cp "$f" "$out/seeds/$t/$name"; fi
}
rm -rf "$out/seeds"
mkdir -p "$out/seeds/mesh" "$out/seeds/env" "$out/seeds/pprt"
shopt -s nullglob
for f in tests/corpus/mesh/* tests/corpus/good/*.{ply,obj,off,stl} tests/corpus/crashes/mesh/* \
         "$data"/meshes/*.{ply,obj,off,stl}; do
  case "${f##*.}" in ply) p='\000' ;; obj) p='\001' ;; off) p='\002' ;; stl) p='\003' ;; *) continue ;; esac
  seed mesh "$f" "$p"
done
for f in tests/corpus/env/* tests/corpus/good/*.{exr,hdr,pfm} tests/corpus/crashes/env/* "$data"/envmaps/*; do
  seed env "$f"
done
for f in tests/corpus/pprt/* tests/corpus/good/*.pprt tests/corpus/crashes/pprt/*; do seed pprt "$f"; done

# ---- run --------------------------------------------------------------------------------------
status=0
summary=""
for t in "${targets[@]}"; do
  mkdir -p "$out/corpus/$t" "$out/artifacts/$t"
  log="$out/fuzz_$t.log"
  echo "fuzz: running fuzz_$t for ${seconds}s (log: $log)"
  start=$(date +%s)
  set +e
  ASAN_OPTIONS="detect_leaks=1:${ASAN_OPTIONS:-}" \
  UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:${UBSAN_OPTIONS:-}" \
    "$out/fuzz_$t" "$out/corpus/$t" "$out/seeds/$t" -dict="fuzz/$t.dict" -max_total_time="$seconds" \
      -timeout=10 -rss_limit_mb=2048 -max_len=65536 -print_final_stats=1 \
      -artifact_prefix="$out/artifacts/$t/" > "$log" 2>&1
  rc=$?
  set -e
  took=$(( $(date +%s) - start ))
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1 || true)
  cov=$(grep -ao 'cov: [0-9]*' "$log" | tail -1 || true)
  found=$(find "$out/artifacts/$t" -type f | wc -l)
  line="fuzz_$t: ${took}s, ${runs:-?} runs, ${cov:-cov ?}, exit $rc, $found artifact(s) in $out/artifacts/$t"
  echo "$line"
  summary+="$line"$'\n'
  if [ $rc -ne 0 ] || [ "$found" -gt 0 ]; then
    status=1
    grep -a -m5 -E "ERROR: |SUMMARY: |runtime error|unexpected exception" "$log" || true
  fi
done
printf '\n%s' "$summary"
exit $status
