#!/usr/bin/env python3
"""Midpoint subdivision of a triangle mesh (each triangle into four, a new vertex at every edge's
midpoint, shared between the edge's triangles), written as binary little-endian PLY. The
scaling meshes of docs/bench/scaling.txt: the bunny subdivided once (140,235 vertices) and twice
(557,164 vertices, 1.1 M triangles). Unreferenced input vertices are kept, as pprt keeps them.

    bench/subdivide_mesh.py IN.ply OUT.ply [--times N]   (reads ASCII or binary PLY through numpy)
"""
import argparse
import sys

import numpy as np


def read_ply(path):
    data = open(path, "rb").read()
    end = data.index(b"end_header") + len(b"end_header")
    end = data.index(b"\n", end) + 1
    header = data[:end].decode("ascii", "replace").splitlines()
    fmt = next(l.split()[1] for l in header if l.startswith("format"))
    elements, current = [], None
    for line in header:
        parts = line.split()
        if parts[:1] == ["element"]:
            current = [parts[1], int(parts[2]), []]
            elements.append(current)
        elif parts[:1] == ["property"] and current is not None:
            current[2].append(parts[1:])
    body = data[end:]
    verts = faces = None
    if fmt == "ascii":
        lines = body.decode().split("\n")
        i = 0
        for name, count, props in elements:
            rows = lines[i : i + count]
            i += count
            if name == "vertex":
                names = [p[-1] for p in props]
                arr = np.array([[float(x) for x in r.split()[: len(names)]] for r in rows])
                verts = arr[:, [names.index("x"), names.index("y"), names.index("z")]]
            elif name == "face":
                faces = np.array([[int(x) for x in r.split()[1:4]] for r in rows if r.split()[0] == "3"])
    else:
        if fmt != "binary_little_endian":
            sys.exit(f"{path}: unsupported PLY format {fmt}")
        types = {"float": "<f4", "float32": "<f4", "double": "<f8", "uchar": "u1", "uint8": "u1", "char": "i1",
                 "int": "<i4", "int32": "<i4", "uint": "<u4", "uint32": "<u4", "short": "<i2", "ushort": "<u2"}
        off = 0
        for name, count, props in elements:
            if name == "face":
                p = props[0]
                ct, it = types[p[1]], types[p[2]]
                if len(props) != 1:
                    sys.exit(f"{path}: faces with extra properties")
                dt = np.dtype([("n", ct), ("i", it, (3,))])
                rec = np.frombuffer(body, dtype=dt, count=count, offset=off)
                if np.any(rec["n"] != 3):
                    sys.exit(f"{path}: non-triangle faces")
                faces = rec["i"].astype(np.int64)
                off += dt.itemsize * count
            else:
                dt = np.dtype([(p[-1], types[p[0]]) for p in props])
                rec = np.frombuffer(body, dtype=dt, count=count, offset=off)
                off += dt.itemsize * count
                if name == "vertex":
                    verts = np.stack([rec["x"], rec["y"], rec["z"]], 1).astype(np.float64)
    if verts is None or faces is None:
        sys.exit(f"{path}: no vertices or faces")
    return verts, faces


def subdivide(verts, faces):
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.sort(edges, axis=1)
    unique, inverse = np.unique(key, axis=0, return_inverse=True)
    mids = verts.shape[0] + inverse.reshape(3, -1).T  # per face: midpoints of (01, 12, 20)
    new_verts = np.concatenate([verts, 0.5 * (verts[unique[:, 0]] + verts[unique[:, 1]])])
    a, b, c = faces.T
    ab, bc, ca = mids.T
    new_faces = np.concatenate([np.stack(x, 1) for x in ([a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca])])
    return new_verts, new_faces


def write_ply(path, verts, faces):
    header = (f"ply\nformat binary_little_endian 1.0\ncomment midpoint subdivision (bench/subdivide_mesh.py)\n"
              f"element vertex {len(verts)}\nproperty float x\nproperty float y\nproperty float z\n"
              f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n")
    rec = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rec["n"] = 3
    rec["i"] = faces
    with open(path + ".tmp", "wb") as f:
        f.write(header.encode())
        f.write(verts.astype("<f4").tobytes())
        f.write(rec.tobytes())
    import os
    os.replace(path + ".tmp", path)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("input")
    ap.add_argument("output")
    ap.add_argument("--times", type=int, default=1)
    a = ap.parse_args()
    v, f = read_ply(a.input)
    for _ in range(a.times):
        v, f = subdivide(v, f)
    write_ply(a.output, v, f)
    print(f"{a.output}: {len(v)} vertices, {len(f)} triangles")


if __name__ == "__main__":
    main()
