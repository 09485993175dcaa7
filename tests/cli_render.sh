#!/usr/bin/env bash
# pprt render / render --levels / env end to end: a small mesh baked progressively, the pictures are
# valid PNGs (and EXR) of the expected sizes, and failures (a bad environment, a missing level)
# exit non-zero and leave no output. The mesh is one the suite writes and the map a fixture of
# tests/make_corpus.py; tests/data/cli_render.sh runs it on the bunny under Grace Cathedral.
set -euo pipefail
trap 'echo "cli_render.sh: failed at line $LINENO: $BASH_COMMAND" >&2' ERR
pprt="$PPRT_BIN/pprt"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# PNG check with the standard library only: signature, IHDR size, CRC of every chunk, and the image
# data inflates to height * (1 + 3 * width) bytes (8-bit RGB).
png_size() {
  python3 - "$1" <<'PY'
import struct, sys, zlib
data = open(sys.argv[1], 'rb').read()
assert data[:8] == b'\x89PNG\r\n\x1a\n', 'not a PNG signature'
pos, idat, w = 8, b'', None
while pos < len(data):
    n, kind = struct.unpack('>I4s', data[pos:pos + 8])
    body = data[pos + 8:pos + 8 + n]
    crc, = struct.unpack('>I', data[pos + 8 + n:pos + 12 + n])
    assert zlib.crc32(kind + body) & 0xffffffff == crc, 'bad CRC in ' + kind.decode()
    if kind == b'IHDR':
        w, h, depth, colour = struct.unpack('>IIBB', body[:10])
        assert depth == 8 and colour == 2, 'not 8-bit RGB'
    elif kind == b'IDAT':
        idat += body
    pos += 12 + n
    if kind == b'IEND':
        break
assert w is not None and len(zlib.decompress(idat)) == h * (1 + 3 * w), 'bad image data'
print(w, h)
PY
}

mesh="${PPRT_CLI_MESH:-}"
if [ -z "$mesh" ]; then
  mesh="$work/mesh.ply"
  "${PPRT_TEST_MESH:?}" bumpy:2 "$mesh"
fi
env="${PPRT_CLI_ENV:-$PPRT_SOURCE_DIR/tests/corpus/good/latlong.hdr}"

"$pprt" bake "$mesh" --progressive --level 2 -o "$work/T.pprt" -q
for r in 0 1 2; do test -f "$work/T.L$r.pprt"; done

# One render, PNG and EXR.
"$pprt" render "$work/T.pprt" --env "$env" -o "$work/one.png" --exr "$work/one.exr" --width 96 --height 64 -q
[ "$(png_size "$work/one.png")" = "96 64" ]
head -c 4 "$work/one.exr" | od -An -tx1 | grep -q '76 2f 31 01'  # OpenEXR magic

# Same inputs, same bytes (deterministic render and tone mapping).
"$pprt" render "$work/T.pprt" --env "$env" -o "$work/again.png" --width 96 --height 64 -q
cmp "$work/one.png" "$work/again.png"

# The Figure 1 analogue: three panels side by side plus a caption strip.
"$pprt" render "$work/T.pprt" --levels 0,1,2 --env "$env" -o "$work/levels.png" --width 120 --height 100 \
  --azimuth 20 --elevation 10 --fov 35 --exposure -0.5 > "$work/levels.log"
read -r w h < <(png_size "$work/levels.png")
[ "$w" -eq $((3 * 120 + 2 * 6)) ]
[ "$h" -gt 100 ]
grep -q '6 directions' "$work/levels.log"
grep -q '96 directions, [0-9.]* s' "$work/levels.log"

# Several transports given explicitly work too.
"$pprt" render "$work/T.L0.pprt" "$work/T.L2.pprt" --env "$env" -o "$work/pair.png" --width 64 --height 64 -q
read -r w h < <(png_size "$work/pair.png")
[ "$w" -eq $((2 * 64 + 6)) ]

# The environment preview: two lat-long halves with captions.
"$pprt" env "$env" -o "$work/env.png" --level 1 --width 128 -q
read -r w h < <(png_size "$work/env.png")
[ "$w" -eq 128 ]
[ "$h" -gt 128 ]

# Failures exit non-zero and write nothing.
if "$pprt" render "$work/T.pprt" --env "$work/missing.hdr" -o "$work/bad.png" --exr "$work/bad.exr" -q 2> "$work/err"; then
  echo "render with a missing environment succeeded"; exit 1
fi
grep -q 'missing.hdr' "$work/err"
if "$pprt" env "$work/missing.hdr" -o "$work/bad-env.png" -q 2> /dev/null; then
  echo "env with a missing environment succeeded"; exit 1
fi
if "$pprt" render "$work/T.pprt" --levels 0,5 --env "$env" -o "$work/bad-levels.png" -q 2> "$work/err"; then
  echo "render --levels with a missing level succeeded"; exit 1
fi
grep -q 'T.L5.pprt' "$work/err"
if "$pprt" render "$work/T.pprt" --env "$env" -o "$work/no/such/dir/x.png" -q 2> /dev/null; then
  echo "render into a missing folder succeeded"; exit 1
fi
# Captions need their font (FreeType, DejaVu Sans): without it the command fails naming the file.
for cmd in "env $env" "render $work/T.pprt --levels 0,1 --env $env"; do
  # shellcheck disable=SC2086  # cmd is split into its words on purpose
  if PPRT_FONT="$work/no-font.ttf" "$pprt" $cmd -o "$work/bad-font.png" -q 2> "$work/err"; then
    echo "pprt $cmd without its caption font succeeded"; exit 1
  fi
  grep -q 'no-font.ttf' "$work/err"
done
for f in bad.png bad.exr bad-env.png bad-levels.png bad-font.png; do
  if [ -e "$work/$f" ]; then echo "a failed command left $f"; exit 1; fi
done
if ls "$work" | grep -q '\.tmp\.'; then echo "temporary files left behind"; ls "$work"; exit 1; fi
echo "render CLI checks passed"
