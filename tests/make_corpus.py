#!/usr/bin/env python3
"""Generates the corpus of bad inputs under tests/corpus (issue 8): meshes (PLY, OBJ, OFF, STL),
environment maps (OpenEXR, Radiance .hdr, PFM) and .pprt transport files that are truncated,
garbage, declare absurd sizes, hold NaN/Inf, out-of-range indices, wrong magic, a future version,
wrong sizes or bad checksums. Every file is a few hundred bytes at most.

Besides the bad files it writes good/ (one valid file of every format, so the tests can show that
each bad case fails because of its defect, not because the generator writes broken files) and
MANIFEST: one line per bad case, "kind<TAB>path<TAB>expected substring of the error message",
kind = mesh | env | pprt. Files under crashes/ (minimised fuzzer findings, kept by hand) are bad
cases too; MANIFEST lists them with the kind taken from their folder name (crashes/<kind>/...).

Stdlib only (struct, zlib): no numpy or OpenEXR module needed. Deterministic: running it again
rewrites the same bytes.

    python3 tests/make_corpus.py [OUTDIR]   (default: tests/corpus next to this script)
"""
import math
import os
import random
import struct
import sys
import zlib

NAN = float("nan")
INF = float("inf")

cases = []  # (kind, relative path, expected message substring)


def write(out, rel, data):
    path = os.path.join(out, rel)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(path, "wb") as f:
        f.write(data)


def bad(out, kind, rel, data, expect):
    write(out, rel, data)
    cases.append((kind, rel, expect))


def garbage(n, seed):
    r = random.Random(seed)
    return bytes(r.randrange(256) for _ in range(n))


# ---- meshes ---------------------------------------------------------------------------------------

# A tetrahedron: 4 vertices, 4 outward faces.
TET_V = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)]
TET_F = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]


def ply_ascii(verts, faces, nv=None, nf=None, extra_header=""):
    nv = len(verts) if nv is None else nv
    nf = len(faces) if nf is None else nf
    s = "ply\nformat ascii 1.0\n%selement vertex %s\nproperty float x\nproperty float y\nproperty float z\n" % (
        extra_header, nv)
    s += "element face %s\nproperty list uchar int vertex_indices\nend_header\n" % nf
    for v in verts:
        s += " ".join(repr(c) if not isinstance(c, str) else c for c in v) + "\n"
    for f in faces:
        s += "%d %s\n" % (len(f), " ".join(str(i) for i in f))
    return s


def ply_binary(verts, faces, nv=None, nf=None):
    nv = len(verts) if nv is None else nv
    nf = len(faces) if nf is None else nf
    s = ("ply\nformat binary_little_endian 1.0\nelement vertex %s\nproperty float x\nproperty float y\n"
         "property float z\nelement face %s\nproperty list uchar int vertex_indices\nend_header\n" % (nv, nf)).encode()
    for v in verts:
        s += struct.pack("<3f", *v)
    for f in faces:
        s += struct.pack("<B", len(f)) + struct.pack("<%di" % len(f), *f)
    return s


def obj(verts, faces):
    s = "# pprt corpus\n"
    for v in verts:
        s += "v %s\n" % " ".join(str(c) for c in v)
    for f in faces:
        s += "f %s\n" % " ".join(str(i) for i in f)
    return s


def off(verts, faces, nv=None, nf=None):
    nv = len(verts) if nv is None else nv
    nf = len(faces) if nf is None else nf
    s = "OFF\n%s %s 0\n" % (nv, nf)
    for v in verts:
        s += "%s\n" % " ".join(str(c) for c in v)
    for f in faces:
        s += "%d %s\n" % (len(f), " ".join(str(i) for i in f))
    return s


def stl_binary(tris, count=None):
    count = len(tris) if count is None else count
    s = b"pprt corpus binary STL".ljust(80, b" ") + struct.pack("<I", count)
    for t in tris:
        s += struct.pack("<3f", 0, 0, 1)
        for p in t:
            s += struct.pack("<3f", *p)
        s += struct.pack("<H", 0)
    return s


def stl_ascii(tris):
    s = "solid corpus\n"
    for t in tris:
        s += "facet normal 0 0 1\n outer loop\n"
        for p in t:
            s += "  vertex %s\n" % " ".join(str(c) for c in p)
        s += " endloop\nendfacet\n"
    return s + "endsolid corpus\n"


TET_TRIS = [tuple(TET_V[i] for i in f) for f in TET_F]


def meshes(out):
    k = "mesh"
    write(out, "good/tet.ply", ply_ascii(TET_V, TET_F))
    write(out, "good/tet_binary.ply", ply_binary(TET_V, TET_F))
    write(out, "good/tet.obj", obj(TET_V, [tuple(i + 1 for i in f) for f in TET_F]))
    write(out, "good/tet.off", off(TET_V, TET_F))
    write(out, "good/tet.stl", stl_binary(TET_TRIS))
    write(out, "good/tet_ascii.stl", stl_ascii(TET_TRIS))
    # A triangle with a repeated corner among good ones: dropped as degenerate, not an error.
    write(out, "good/tet_degenerate.stl", stl_binary(TET_TRIS + [((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 1.0, 1.0))]))

    # PLY
    good_bin = ply_binary(TET_V, TET_F)
    good_asc = ply_ascii(TET_V, TET_F).encode()
    bad(out, k, "mesh/ply_zero_bytes.ply", b"", "empty")
    bad(out, k, "mesh/ply_truncated_binary.ply", good_bin[:len(good_bin) - 7], "truncated")
    bad(out, k, "mesh/ply_truncated_binary_vertices.ply", good_bin[:good_bin.index(b"end_header\n") + 11 + 20],
        "truncated")
    bad(out, k, "mesh/ply_truncated_ascii.ply", good_asc[:len(good_asc) - 6], "truncated")
    bad(out, k, "mesh/ply_truncated_header.ply", good_asc[:good_asc.index(b"property float y")], "end_header")
    bad(out, k, "mesh/ply_truncated_header_midline.ply", good_asc[:40], "")
    bad(out, k, "mesh/ply_garbage.ply", garbage(300, 1), "not a PLY")
    bad(out, k, "mesh/ply_garbage_body.ply", good_bin[:good_bin.index(b"end_header\n") + 11] + garbage(40, 2),
        "truncated")
    bad(out, k, "mesh/ply_huge_vertices.ply", ply_ascii(TET_V, TET_F, nv=10**12), "1000000000000")
    bad(out, k, "mesh/ply_huge_vertices_binary.ply", ply_binary(TET_V, TET_F, nv=10**12), "1000000000000")
    bad(out, k, "mesh/ply_huge_faces.ply", ply_binary(TET_V, TET_F, nf=10**12), "1000000000000")
    bad(out, k, "mesh/ply_count_overflow.ply", ply_ascii(TET_V, TET_F, nv="99999999999999999999999"), "count")
    bad(out, k, "mesh/ply_negative_count.ply", ply_ascii(TET_V, TET_F, nv="-4"), "count")
    bad(out, k, "mesh/ply_index_out_of_range.ply", ply_ascii(TET_V, TET_F[:3] + [(1, 2, 7)]), "out of range")
    bad(out, k, "mesh/ply_index_negative.ply", ply_binary(TET_V, TET_F[:3] + [(1, -1, 3)]), "out of range")
    bad(out, k, "mesh/ply_index_huge.ply", ply_binary(TET_V, [(0, 1, 2147483647)] + TET_F[1:]), "out of range")
    bad(out, k, "mesh/ply_nan.ply", ply_ascii([TET_V[0], ("1", "nan", "0")] + TET_V[2:], TET_F), "non-finite")
    bad(out, k, "mesh/ply_inf.ply", ply_ascii(TET_V[:3] + [("0", "0", "inf")], TET_F), "non-finite")
    bad(out, k, "mesh/ply_nan_binary.ply", ply_binary([TET_V[0], (1.0, NAN, 0.0)] + TET_V[2:], TET_F), "non-finite")
    bad(out, k, "mesh/ply_inf_binary.ply", ply_binary(TET_V[:3] + [(0.0, -INF, 0.0)], TET_F), "non-finite")
    bad(out, k, "mesh/ply_empty.ply", ply_ascii([], []), "no faces")
    bad(out, k, "mesh/ply_vertices_only.ply",
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        "end_header\n0 0 0\n1 0 0\n0 1 0\n", "no faces")
    bad(out, k, "mesh/ply_no_xyz.ply",
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float a\nproperty float b\nproperty float c\n"
        "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
        "x, y or z")
    bad(out, k, "mesh/ply_all_degenerate.ply", ply_ascii(TET_V, [(0, 0, 0), (1, 1, 2), (3, 3, 3)]), "degenerate")
    bad(out, k, "mesh/ply_list_count_huge.ply",
        good_bin[:good_bin.index(b"end_header\n") + 11 + 48] + struct.pack("<B", 255) + struct.pack("<3i", 0, 1, 2),
        "truncated")
    bad(out, k, "mesh/ply_bad_format_version.ply", good_asc.replace(b"ascii 1.0", b"ascii x.y"), "version")
    bad(out, k, "mesh/ply_unknown_format.ply", good_asc.replace(b"ascii 1.0", b"utf8 1.0"), "format")
    bad(out, k, "mesh/ply_unknown_type.ply", good_asc.replace(b"property float x", b"property quad x"), "type")
    bad(out, k, "mesh/ply_float_list_count.ply", good_asc.replace(b"list uchar int", b"list float int"), "list")
    bad(out, k, "mesh/ply_text_in_binary.ply", good_asc.replace(b"format ascii", b"format binary_big_endian"),
        "")
    bad(out, k, "mesh/ply_bad_number.ply", good_asc.replace(b"\n1.0 0.0 0.0\n", b"\n1.0 zero 0.0\n"), "parse")

    # OBJ
    faces1 = [tuple(i + 1 for i in f) for f in TET_F]
    bad(out, k, "mesh/obj_zero_bytes.obj", b"", "empty")
    bad(out, k, "mesh/obj_garbage.obj", garbage(300, 3), "")
    bad(out, k, "mesh/obj_no_faces.obj", obj(TET_V, []), "no faces")
    bad(out, k, "mesh/obj_comments_only.obj", "# nothing here\n# at all\n", "no faces")
    bad(out, k, "mesh/obj_index_out_of_range.obj", obj(TET_V, faces1[:3] + [(2, 3, 9)]), "vertex 9")
    bad(out, k, "mesh/obj_negative_out_of_range.obj", obj(TET_V, faces1[:3] + [(-1, -2, -9)]), "-9")
    bad(out, k, "mesh/obj_index_zero.obj", obj(TET_V, faces1[:3] + [(0, 1, 2)]), "index 0")
    bad(out, k, "mesh/obj_index_overflow.obj", obj(TET_V, faces1[:3] + [(1, 2, 99999999999999999999)]), "vertex")
    bad(out, k, "mesh/obj_nan.obj", obj(TET_V[:3] + [("nan", 0, 1)], faces1), "non-finite")
    bad(out, k, "mesh/obj_inf.obj", obj(TET_V[:3] + [(0, "-inf", 1)], faces1), "non-finite")
    bad(out, k, "mesh/obj_truncated_vertex.obj", obj(TET_V[:3] + [(0, 0)], faces1), "three numbers")
    good_obj = obj(TET_V, faces1)
    bad(out, k, "mesh/obj_truncated.obj", good_obj[:good_obj.index("v 0.0 0.0 1.0") + 6], "")
    bad(out, k, "mesh/obj_bad_reference.obj", obj(TET_V, faces1[:3] + [("1", "x", "3")]), "bad vertex reference")

    # OFF
    bad(out, k, "mesh/off_zero_bytes.off", b"", "empty")
    bad(out, k, "mesh/off_garbage.off", garbage(300, 4), "OFF")
    bad(out, k, "mesh/off_empty.off", "OFF\n0 0 0\n", "")
    bad(out, k, "mesh/off_no_faces.off", off(TET_V, []), "no faces")
    bad(out, k, "mesh/off_truncated.off", off(TET_V[:2], [], nv=4, nf=4), "")
    bad(out, k, "mesh/off_truncated_faces.off", off(TET_V, TET_F[:2], nf=4), "truncated")
    bad(out, k, "mesh/off_huge.off", off(TET_V, TET_F, nv=10**12), "1000000000000")
    bad(out, k, "mesh/off_huge_faces.off", off(TET_V, TET_F, nf=10**12), "1000000000000")
    bad(out, k, "mesh/off_index_out_of_range.off", off(TET_V, TET_F[:3] + [(1, 2, 4)]), "out of range")
    bad(out, k, "mesh/off_index_negative.off", off(TET_V, TET_F[:3] + [(1, 2, -1)]), "")
    bad(out, k, "mesh/off_inf.off", off(TET_V[:3] + [("0", "inf", "1")], TET_F), "non-finite")
    bad(out, k, "mesh/off_nan.off", off(TET_V[:3] + [("nan", "0", "1")], TET_F), "non-finite")
    bad(out, k, "mesh/off_bad_corner_count.off", off(TET_V, TET_F[:3] + [(1, 2, 3)]).replace("\n3 1 2 3", "\n9 1 2 3"),
        "")
    bad(out, k, "mesh/off_bad_count.off", "OFF\nfour 4 0\n", "count")

    # STL
    good_stl = stl_binary(TET_TRIS)
    bad(out, k, "mesh/stl_zero_bytes.stl", b"", "empty")
    bad(out, k, "mesh/stl_garbage.stl", garbage(300, 5), "")
    bad(out, k, "mesh/stl_truncated_binary.stl", good_stl[:len(good_stl) - 30], "")
    bad(out, k, "mesh/stl_header_only.stl", good_stl[:84], "")
    bad(out, k, "mesh/stl_short_header.stl", good_stl[:50], "")
    bad(out, k, "mesh/stl_huge_count.stl", stl_binary(TET_TRIS, count=0xffffffff), "")
    bad(out, k, "mesh/stl_zero_triangles.stl", stl_binary([], count=0), "no faces")
    nan_tris = [TET_TRIS[0], ((0.0, 0.0, 0.0), (1.0, NAN, 0.0), (0.0, 1.0, 0.0))] + TET_TRIS[2:]
    bad(out, k, "mesh/stl_nan_binary.stl", stl_binary(nan_tris), "non-finite")
    bad(out, k, "mesh/stl_ascii_truncated.stl", stl_ascii(TET_TRIS)[:-60], "")
    bad(out, k, "mesh/stl_ascii_nan.stl", stl_ascii(TET_TRIS).replace("vertex 1.0 0.0 0.0", "vertex 1.0 nan 0.0", 1),
        "non-finite")
    bad(out, k, "mesh/stl_ascii_short_vertex.stl", stl_ascii(TET_TRIS).replace("vertex 1.0 0.0 0.0", "vertex 1.0", 1),
        "three numbers")
    bad(out, k, "mesh/stl_ascii_no_facets.stl", "solid nothing\nendsolid nothing\n", "no faces")
    all_degenerate = [((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))] * 3
    bad(out, k, "mesh/stl_all_degenerate.stl", stl_binary(all_degenerate), "degenerate")
    bad(out, k, "mesh/stl_ascii_all_degenerate.stl", stl_ascii(all_degenerate), "degenerate")

    # Other
    bad(out, k, "mesh/unknown_extension.xyz", ply_ascii(TET_V, TET_F), "extension")
    bad(out, k, "mesh/no_extension", ply_ascii(TET_V, TET_F), "extension")
    bad(out, k, "mesh/is_a_directory.ply/.keep", b"", "directory")
    cases.pop()  # the entry is the folder, not the file in it
    cases.append((k, "mesh/is_a_directory.ply", "directory"))
    cases.append((k, "mesh/missing_file.ply", "missing_file.ply"))  # not written: a missing input


# ---- environment maps -----------------------------------------------------------------------------

def latlong_texels(w, h, value=None):
    px = []
    for y in range(h):
        for x in range(w):
            v = value if value is not None else 0.1 + 0.8 * (x + y) / (w + h)
            px.append((v, 0.5 * v, 0.25 + v))
    return px


def exr(w, h, texels, data_window=None, offsets_fn=None, channels=("B", "G", "R")):
    """Uncompressed scanline OpenEXR, FLOAT channels."""
    def attr(name, typ, value):
        return name.encode() + b"\0" + typ.encode() + b"\0" + struct.pack("<i", len(value)) + value

    xmin, ymin, xmax, ymax = data_window if data_window else (0, 0, w - 1, h - 1)
    ch = b""
    for c in channels:
        ch += c.encode() + b"\0" + struct.pack("<iB3xii", 2, 0, 1, 1)
    ch += b"\0"
    header = b"\x76\x2f\x31\x01" + struct.pack("<i", 2)
    header += attr("channels", "chlist", ch)
    header += attr("compression", "compression", b"\0")
    header += attr("dataWindow", "box2i", struct.pack("<4i", xmin, ymin, xmax, ymax))
    # The display window stays sane: the data window is what the reader allocates.
    header += attr("displayWindow", "box2i", struct.pack("<4i", 0, 0, max(w - 1, 0), max(h - 1, 0)))
    header += attr("lineOrder", "lineOrder", b"\0")
    header += attr("pixelAspectRatio", "float", struct.pack("<f", 1.0))
    header += attr("screenWindowCenter", "v2f", struct.pack("<2f", 0, 0))
    header += attr("screenWindowWidth", "float", struct.pack("<f", 1.0))
    header += b"\0"
    rows = h
    table_at = len(header)
    data_at = table_at + 8 * rows
    blocks = b""
    offsets = []
    for y in range(rows):
        offsets.append(data_at + len(blocks))
        line = b""
        for ci, c in enumerate(channels):
            comp = {"R": 0, "G": 1, "B": 2}.get(c, 0)
            for x in range(w):
                idx = y * w + x
                line += struct.pack("<f", texels[idx][comp] if idx < len(texels) else 0.0)
        blocks += struct.pack("<ii", ymin + y, len(line)) + line
    if offsets_fn:
        offsets = offsets_fn(offsets)
    return header + struct.pack("<%dQ" % rows, *offsets) + blocks


def exr_header_only(data_window):
    """A header declaring data_window, then an offset table of a single entry: as small as a huge
    declared image can be."""
    full = exr(1, 1, [(1, 1, 1)], data_window=data_window)
    return full


def hdr_rgbe(v):
    m = max(v)
    if m < 1e-32:
        return bytes([0, 0, 0, 0])
    e = math.frexp(m)[1]
    scale = 256.0 / (2.0 ** e)
    return bytes([int(v[0] * scale), int(v[1] * scale), int(v[2] * scale), e + 128])


def hdr(w, h, texels, resolution=None, fmt="FORMAT=32-bit_rle_rgbe"):
    s = b"#?RADIANCE\n# pprt corpus\n"
    if fmt:
        s += fmt.encode() + b"\n"
    s += b"\n"
    s += (resolution if resolution is not None else "-Y %d +X %d" % (h, w)).encode() + b"\n"
    for t in texels:  # flat (uncompressed) pixels
        s += hdr_rgbe(t)
    return s


def hdr_rle_scanline_header(w):
    return bytes([2, 2, (w >> 8) & 0xff, w & 0xff])


def pfm(w, h, texels, color=True, scale="-1.0", dims=None):
    s = (b"PF\n" if color else b"Pf\n")
    s += (dims if dims is not None else "%d %d" % (w, h)).encode() + b"\n" + scale.encode() + b"\n"
    for t in texels:
        if color:
            s += struct.pack("<3f", *t)
        else:
            s += struct.pack("<f", t[0])
    return s


def envs(out):
    k = "env"
    W, H = 8, 4
    tex = latlong_texels(W, H)
    good_exr = exr(W, H, tex)
    good_hdr = hdr(W, H, tex)
    good_pfm = pfm(W, H, tex)
    write(out, "good/latlong.exr", good_exr)
    write(out, "good/latlong.hdr", good_hdr)
    write(out, "good/latlong.pfm", good_pfm)
    write(out, "good/latlong_grey.pfm", pfm(W, H, tex, color=False))

    # OpenEXR
    header_len = good_exr.index(struct.pack("<Q", len(good_exr) - (W * 12 + 8) * H))
    bad(out, k, "env/exr_zero_bytes.exr", b"", "empty")
    bad(out, k, "env/exr_magic_only.exr", good_exr[:4], "")
    bad(out, k, "env/exr_truncated_header.exr", good_exr[:60], "")
    bad(out, k, "env/exr_truncated_offsets.exr", good_exr[:header_len + 12], "")
    bad(out, k, "env/exr_truncated_data.exr", good_exr[:len(good_exr) - 40], "")
    bad(out, k, "env/exr_truncated_half.exr", good_exr[:len(good_exr) // 2], "")
    bad(out, k, "env/exr_garbage.exr", good_exr[:8] + garbage(200, 6), "")
    bad(out, k, "env/exr_zero_size.exr", exr(W, H, tex, data_window=(0, 0, -1, -1)), "")
    bad(out, k, "env/exr_inverted_window.exr", exr(W, H, tex, data_window=(5, 5, 0, 0)), "")
    bad(out, k, "env/exr_huge.exr", exr_header_only((0, 0, 2**30, 2**30)), "")
    bad(out, k, "env/exr_huge_width.exr", exr_header_only((0, 0, 2**31 - 2, 0)), "")
    bad(out, k, "env/exr_extreme_window.exr", exr_header_only((-2**31, -2**31, 2**31 - 1, 2**31 - 1)), "")
    bad(out, k, "env/exr_40k_square.exr", exr_header_only((0, 0, 39999, 39999)), "")
    bad(out, k, "env/exr_tall.exr", exr_header_only((0, 0, 0, 99999999)), "")
    bad(out, k, "env/exr_tall_max.exr", exr_header_only((0, 0, 0, 2**31 - 2)), "")
    bad(out, k, "env/exr_large_small_file.exr", exr_header_only((0, 0, 99999, 49999)), "")
    bad(out, k, "env/exr_nan.exr", exr(W, H, tex[:5] + [(1.0, NAN, 1.0)] + tex[6:]), "NaN")
    bad(out, k, "env/exr_inf.exr", exr(W, H, tex[:9] + [(INF, 1.0, 1.0)] + tex[10:]), "Inf")
    bad(out, k, "env/exr_negative.exr", exr(W, H, tex[:3] + [(1.0, 1.0, -2.0)] + tex[4:]), "negative")
    bad(out, k, "env/exr_bad_offsets.exr", exr(W, H, tex, offsets_fn=lambda o: [x + 10**9 for x in o]), "")
    bad(out, k, "env/exr_bad_aspect.exr", exr(5, 3, latlong_texels(5, 3)), "layout")

    # Radiance .hdr
    bad(out, k, "env/hdr_zero_bytes.hdr", b"", "empty")
    bad(out, k, "env/hdr_signature_only.hdr", b"#?RADIANCE\n", "truncated")
    bad(out, k, "env/hdr_truncated_header.hdr", good_hdr[:30], "truncated")
    bad(out, k, "env/hdr_truncated_data.hdr", good_hdr[:len(good_hdr) - 10], "truncated")
    bad(out, k, "env/hdr_garbage.hdr", b"#?RADIANCE\n" + garbage(200, 7), "")
    bad(out, k, "env/hdr_no_format.hdr", hdr(W, H, tex, fmt=None), "FORMAT")
    bad(out, k, "env/hdr_bad_format.hdr", hdr(W, H, tex, fmt="FORMAT=32-bit_rle_xyze"), "format")
    bad(out, k, "env/hdr_zero_size.hdr", hdr(0, 0, [], resolution="-Y 0 +X 0"), "zero size")
    bad(out, k, "env/hdr_huge.hdr", hdr(1, 1, tex[:1], resolution="-Y 1000000000 +X 1000000000"), "1000000000")
    bad(out, k, "env/hdr_huge_rle.hdr", hdr(1, 1, [], resolution="-Y 30000 +X 30000") +
        hdr_rle_scanline_header(30000) + garbage(64, 8), "")
    bad(out, k, "env/hdr_negative_size.hdr", hdr(1, 1, tex[:1], resolution="-Y -4 +X 8"), "")
    bad(out, k, "env/hdr_bad_resolution.hdr", hdr(W, H, tex, resolution="-Y four +X eight"), "resolution")
    bad(out, k, "env/hdr_column_major.hdr", hdr(W, H, tex, resolution="+X 8 -Y 4"), "")
    # RLE scanlines: a run that overflows the line, and one that stops short.
    rle = hdr(W * 2, H, [], resolution="-Y %d +X %d" % (H, W * 2))
    line = hdr_rle_scanline_header(W * 2)
    bad(out, k, "env/hdr_bad_rle.hdr", rle + (line + bytes([128 + 100, 7]) * 4) * H, "RLE")
    bad(out, k, "env/hdr_truncated_rle.hdr", rle + line + bytes([128 + 16, 7]) * 2, "")
    bad(out, k, "env/hdr_zero_run_rle.hdr", rle + (line + bytes([0, 0]) * 8) * H, "")
    bad(out, k, "env/hdr_bad_exposure.hdr", good_hdr.replace(b"# pprt corpus", b"EXPOSURE=-1"), "EXPOSURE")

    # PFM
    bad(out, k, "env/pfm_zero_bytes.pfm", b"", "empty")
    bad(out, k, "env/pfm_magic_only.pfm", b"PF\n", "truncated")
    bad(out, k, "env/pfm_truncated.pfm", good_pfm[:len(good_pfm) - 13], "truncated")
    bad(out, k, "env/pfm_truncated_header.pfm", b"PF\n8 4\n", "")
    bad(out, k, "env/pfm_garbage.pfm", b"PF\n" + garbage(200, 9), "")
    bad(out, k, "env/pfm_zero_size.pfm", pfm(0, 0, [], dims="0 0"), "zero size")
    bad(out, k, "env/pfm_zero_width.pfm", pfm(0, 4, [], dims="0 4"), "zero size")
    bad(out, k, "env/pfm_huge.pfm", pfm(1, 1, tex[:1], dims="100000000 100000000"), "100000000")
    bad(out, k, "env/pfm_overflow.pfm", pfm(1, 1, tex[:1], dims="9223372036854775807 9223372036854775807"), "")
    bad(out, k, "env/pfm_negative_size.pfm", pfm(1, 1, tex[:1], dims="-8 4"), "width")
    bad(out, k, "env/pfm_bad_scale.pfm", pfm(W, H, tex, scale="0"), "scale")
    bad(out, k, "env/pfm_nan_scale.pfm", pfm(W, H, tex, scale="nan"), "scale")
    bad(out, k, "env/pfm_nan.pfm", pfm(W, H, tex[:7] + [(NAN, 1, 1)] + tex[8:]), "NaN")
    bad(out, k, "env/pfm_inf.pfm", pfm(W, H, tex[:2] + [(1, INF, 1)] + tex[3:]), "Inf")
    bad(out, k, "env/pfm_negative.pfm", pfm(W, H, tex[:1] + [(1, 1, -0.5)] + tex[2:]), "negative")
    bad(out, k, "env/pfm_bad_aspect.pfm", pfm(5, 3, latlong_texels(5, 3)), "layout")

    # Neither
    bad(out, k, "env/unknown_magic.exr", b"this is not an image\n", "not a supported image")
    bad(out, k, "env/png_magic.hdr", b"\x89PNG\r\n\x1a\n" + garbage(40, 10), "not a supported image")
    bad(out, k, "env/is_a_directory.exr/.keep", b"", "")
    cases.pop()
    cases.append((k, "env/is_a_directory.exr", "regular file"))
    cases.append((k, "env/missing_file.exr", "missing_file.exr"))


# ---- .pprt ----------------------------------------------------------------------------------------

MAGIC = b"PPRT\0\r\n\x1a"


def crc(b):
    return zlib.crc32(b) & 0xffffffff


def pprt_header(nv, level, cells, channels, dtype, bounces, ntri, blocks, version=1, header_bytes=52, fix_crc=True,
                extra=b""):
    h = MAGIC + struct.pack("<10I", version, header_bytes, nv, level, cells, channels, dtype, bounces, ntri, blocks)
    h += extra
    return h + struct.pack("<I", crc(h) if fix_crc else 0xdeadbeef)


def block(tag, raw, crc_value=None, compressed=None, raw_size=None):
    z = zlib.compress(raw, 1) if compressed is None else compressed
    return (tag + struct.pack("<QQI", len(raw) if raw_size is None else raw_size, len(z),
                              crc(raw) if crc_value is None else crc_value) + z)


def pprt_file(nv=3, level=0, channels=1, tris=(0, 1, 2), transport=None, positions=None, normals=None,
              report=b'{"corpus": true}', header=None, blocks_fn=None, header_kw=None):
    cells = 6 * 4 ** level
    if transport is None:
        transport = [0.25 + 0.01 * i for i in range(channels * nv * cells)]
    if positions is None:
        positions = [0, 0, 0, 1, 0, 0, 0, 1, 0] + [0.5] * (3 * nv - 9)
    if normals is None:
        normals = [0, 0, 1] * nv
    secs = [(b"TRNS", struct.pack("<%df" % len(transport), *transport)),
            (b"POSN", struct.pack("<%df" % len(positions), *positions)),
            (b"NRML", struct.pack("<%df" % len(normals), *normals)),
            (b"TRIS", struct.pack("<%dI" % len(tris), *tris)),
            (b"RPRT", report)]
    blocks = [block(t, d) for t, d in secs if d]
    if blocks_fn:
        blocks = blocks_fn(blocks)
    kw = dict(nv=nv, level=level, cells=cells, channels=channels, dtype=0, bounces=1, ntri=len(tris) // 3,
              blocks=len(blocks))
    kw.update(header_kw or {})
    h = header if header is not None else pprt_header(**kw)
    return h + b"".join(blocks)


def pprts(out):
    k = "pprt"
    good = pprt_file()
    write(out, "good/tri.pprt", good)
    write(out, "good/tri_rgb.pprt", pprt_file(channels=3))
    # dtype 1: the same file with its transport block byte-planed (byte b of every float, b = 0..3),
    # written here independently of the C++ writer; it must read back as tri.pprt does.
    def planed(blocks):
        trns = struct.pack("<18f", *[0.25 + 0.01 * i for i in range(18)])
        planes = b"".join(trns[b::4] for b in range(4))
        return [block(b"TRNS", trns, compressed=zlib.compress(planes, 1))] + blocks[1:]
    write(out, "good/tri_planes.pprt", pprt_file(blocks_fn=planed, header_kw={"dtype": 1}))
    first_block = 52
    trns_len = 24 + len(zlib.compress(struct.pack("<18f", *[0.25 + 0.01 * i for i in range(18)]), 1))

    bad(out, k, "pprt/zero_bytes.pprt", b"", "")
    bad(out, k, "pprt/wrong_magic.pprt", b"PPRX" + good[4:], "magic")
    bad(out, k, "pprt/ply_magic.pprt", b"ply\nformat ascii 1.0\n" + good[21:], "magic")
    bad(out, k, "pprt/garbage.pprt", garbage(200, 11), "magic")
    bad(out, k, "pprt/future_version.pprt", pprt_file(header_kw={"version": 3}), "version")
    bad(out, k, "pprt/version_zero.pprt", pprt_file(header_kw={"version": 0}), "version")
    bad(out, k, "pprt/bad_header_crc.pprt", good[:20] + bytes([good[20] ^ 1]) + good[21:], "checksum")
    bad(out, k, "pprt/header_crc_zeroed.pprt", pprt_file(header_kw={"fix_crc": False}), "checksum")
    bad(out, k, "pprt/header_size_small.pprt", pprt_file(header_kw={"header_bytes": 8}), "header")
    bad(out, k, "pprt/header_size_huge.pprt", pprt_file(header_kw={"header_bytes": 0x7fffffff}), "header")
    bad(out, k, "pprt/header_size_beyond_file.pprt", pprt_file(header_kw={"header_bytes": 4000}), "")
    bad(out, k, "pprt/bad_block_crc.pprt", pprt_file(blocks_fn=lambda b: [b[0][:20] + b"\0\0\0\0" + b[0][24:]] + b[1:]),
        "checksum")
    corrupt = bytearray(good)
    corrupt[first_block + 24 + 5] ^= 0x40
    bad(out, k, "pprt/corrupt_data.pprt", bytes(corrupt), "")
    # Wrong sizes: the header and the blocks disagree (CRCs are right).
    bad(out, k, "pprt/more_vertices_than_data.pprt", pprt_file(header_kw={"nv": 4}), "")
    bad(out, k, "pprt/fewer_vertices_than_data.pprt", pprt_file(header_kw={"nv": 2}), "")
    bad(out, k, "pprt/wrong_cell_count.pprt", pprt_file(header_kw={"cells": 7}), "cells")
    bad(out, k, "pprt/wrong_level.pprt", pprt_file(header_kw={"level": 1}), "")
    bad(out, k, "pprt/huge_level.pprt", pprt_file(header_kw={"level": 40, "cells": 0}), "level")
    bad(out, k, "pprt/bad_channels.pprt", pprt_file(header_kw={"channels": 2}), "channels")
    bad(out, k, "pprt/bad_dtype.pprt", pprt_file(header_kw={"dtype": 2}), "dtype")
    bad(out, k, "pprt/huge_vertices.pprt", pprt_file(header_kw={"nv": 0xffffffff, "level": 14, "cells": 6 * 4**14}),
        "declares more data")
    bad(out, k, "pprt/huge_triangles.pprt", pprt_file(header_kw={"ntri": 0xffffffff}), "")
    bad(out, k, "pprt/huge_block_count.pprt", pprt_file(header_kw={"blocks": 0xffffffff}), "")
    bad(out, k, "pprt/missing_block.pprt", pprt_file(blocks_fn=lambda b: b[1:]), "")
    bad(out, k, "pprt/duplicate_block.pprt", pprt_file(blocks_fn=lambda b: [b[0], b[0]] + b[1:]), "")
    bad(out, k, "pprt/unknown_tag.pprt", pprt_file(blocks_fn=lambda b: [b"XXXX" + b[0][4:]] + b[1:]), "tag")
    bad(out, k, "pprt/block_raw_huge.pprt",
        pprt_file(blocks_fn=lambda b: [block(b"TRNS", b"\0" * 72, raw_size=1 << 40)] + b[1:]), "")
    bad(out, k, "pprt/block_raw_lies.pprt",
        pprt_file(blocks_fn=lambda b: [block(b"TRNS", struct.pack("<18f", *range(18)), raw_size=36)] + b[1:]), "")
    bad(out, k, "pprt/block_compressed_huge.pprt",
        pprt_file(blocks_fn=lambda b: [b[0][:12] + struct.pack("<Q", 1 << 62) + b[0][20:]] + b[1:]), "")
    bad(out, k, "pprt/block_not_zlib.pprt",
        pprt_file(blocks_fn=lambda b: [block(b"TRNS", struct.pack("<18f", *range(18)),
                                             compressed=garbage(40, 12))] + b[1:]), "")
    bad(out, k, "pprt/triangle_out_of_range.pprt", pprt_file(tris=(0, 1, 7)), "references vertex")
    bad(out, k, "pprt/trailing_data.pprt", good + b"extra", "trailing")
    for cut in (5, 30, 52, 60, first_block + trns_len - 3, first_block + trns_len + 10, len(good) - 1):
        bad(out, k, "pprt/truncated_%d.pprt" % cut, good[:cut], "")
    bad(out, k, "pprt/is_a_directory.pprt/.keep", b"", "")
    cases.pop()
    cases.append((k, "pprt/is_a_directory.pprt", "directory"))
    cases.append((k, "pprt/missing_file.pprt", "missing_file.pprt"))


def crash_cases(out):
    """Fuzzer findings kept by hand in tests/corpus/crashes/<kind>/ (copied when OUTDIR is elsewhere)."""
    import shutil
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus", "crashes")
    if not os.path.isdir(root):
        return
    for kind in sorted(os.listdir(root)):
        d = os.path.join(root, kind)
        if kind not in ("mesh", "env", "pprt") or not os.path.isdir(d):
            continue
        for name in sorted(os.listdir(d)):
            if name.startswith("."):
                continue
            dst = os.path.join(out, "crashes", kind, name)
            if os.path.abspath(dst) != os.path.abspath(os.path.join(d, name)):
                os.makedirs(os.path.dirname(dst), exist_ok=True)
                shutil.copyfile(os.path.join(d, name), dst)
            if name.endswith(".txt"):  # notes about a finding, not a case
                continue
            cases.append((kind, "crashes/%s/%s" % (kind, name), ""))


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus")
    os.makedirs(out, exist_ok=True)
    meshes(out)
    envs(out)
    pprts(out)
    crash_cases(out)
    with open(os.path.join(out, "MANIFEST"), "w") as f:
        f.write("# kind\tpath (relative to this folder)\texpected substring of the message (besides the path)\n")
        f.write("# Generated by tests/make_corpus.py; every case must fail with a clear error naming the file.\n")
        for kind, rel, expect in cases:
            f.write("%s\t%s\t%s\n" % (kind, rel, expect))
    print("make_corpus: %d bad cases under %s" % (len(cases), out))


if __name__ == "__main__":
    main()
