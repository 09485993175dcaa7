#!/usr/bin/env bash
# Installs the build into a temporary prefix and builds examples/minimal.c against the installed
# copy three ways: pkg-config, find_package(pprt), and checks the soname and exported symbols.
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
