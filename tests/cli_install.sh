#!/usr/bin/env bash
# Installs the build into a temporary prefix and builds examples/minimal.c against the installed
# copy three ways: pkg-config, find_package(pprt), and checks the soname and exported symbols (pprt*
# only, none of the tools') and that the installed CLI runs on its own.
set -euo pipefail
trap 'echo "cli_install.sh: failed at line $LINENO: $BASH_COMMAND" >&2' ERR
prefix=$(mktemp -d)
work=$(mktemp -d)
trap 'rm -rf "$prefix" "$work"' EXIT
cmake --install "$PPRT_BUILD_DIR" --prefix "$prefix" > /dev/null
lib=$(ls "$prefix"/lib*/libpprt.so.1)
test -f "$prefix/include/pprt/pprt.h"
test -f "$prefix/include/pprt/pprt.hpp"
readelf -d "$lib" | grep -q 'SONAME.*libpprt.so.1'
# Only pprt* symbols are exported.
if nm -D --defined-only "$lib" | awk '{print $3}' | grep -v '^pprt' | grep -v '^_' | grep -q .; then
  echo "non-pprt symbols exported:"; nm -D --defined-only "$lib" | awk '{print $3}' | grep -v '^pprt' | head; exit 1
fi
# The tools (lib/tools/pprt_tools.h: pictures, text, image writers, the reference tracer, the
# measurement switches) are not libpprt's ABI: neither exported nor installed.
tools='^pprt(RenderDefaultCamera|RenderImage|RenderEnvironmentImage|ImageAutoExposure|ToneMapImage|DrawImageText|WriteImagePNG|WriteImageEXR|ReferenceRadiance|SaveSceneRadiancePLY|ToolsSetBakeMeasurement|WriteFileAtomically)$'
if nm -D --defined-only "$lib" | awk '{print $3}' | grep -Eq "$tools"; then
  echo "tool symbols exported by libpprt:"; nm -D --defined-only "$lib" | awk '{print $3}' | grep -E "$tools"; exit 1
fi
nm -D --defined-only "$lib" | awk '{print $3}' | grep -qx pprtRelight  # the check above reads real exports
test ! -e "$prefix/include/pprt/pprt_tools.h"
# The installed CLI carries the tools and the engine itself (static): it runs without libpprt.so.
"$prefix/bin/pprt" --help > /dev/null
if ldd "$prefix/bin/pprt" | grep -q 'libpprt\.so'; then echo "the installed pprt links libpprt.so"; exit 1; fi
libdir=$(dirname "$lib")
export PKG_CONFIG_PATH="$libdir/pkgconfig"
cc -std=c99 -Wall -Werror "$PPRT_SOURCE_DIR/examples/minimal.c" $(pkg-config --cflags --libs pprt) -o "$work/minimal_pc"
LD_LIBRARY_PATH="$libdir" "$work/minimal_pc"
mkdir -p "$work/cmake"
cat > "$work/cmake/CMakeLists.txt" <<CMAKE
cmake_minimum_required(VERSION 3.18)
project(minimal C)
find_package(pprt REQUIRED)
add_executable(minimal $PPRT_SOURCE_DIR/examples/minimal.c)
target_link_libraries(minimal PRIVATE pprt::pprt)
CMAKE
cmake -S "$work/cmake" -B "$work/cmake/build" -DCMAKE_PREFIX_PATH="$prefix" > /dev/null
cmake --build "$work/cmake/build" > /dev/null
LD_LIBRARY_PATH="$libdir" "$work/cmake/build/minimal"
echo "install check passed"
