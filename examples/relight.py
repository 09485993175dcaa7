#!/usr/bin/env python3
"""Bake the Stanford bunny once, relight it under two light probes, save a picture.

    pip install ./bindings/python matplotlib
    PPRT_DATA_DIR=/path/to/shared/data python examples/relight.py [--level 3] [--out relight.png]

The bake runs once (progressively: each level is reported as it is published; Ctrl-C stops it).
Relighting under a probe is one matrix-vector product per channel on the device, so the picture
shows the same transport under two probes (and any number more would cost next to nothing).
Drawn with matplotlib: the mesh projected orthographically, triangles painted back to front,
each coloured with its vertices' mean radiance (exposed to the 99th percentile, gamma 2.2).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

import pprt

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("PPRT_DATA_DIR") or REPO.parent / "shared" / "data")
PROBES = ["rnl_cross.hdr", "grace_cross.hdr"]


def tone_map(rgb: np.ndarray) -> np.ndarray:
    """Exposure from the 99th percentile, then clamp and gamma 2.2: keeps each probe's colour cast."""
    white = max(float(np.percentile(rgb.max(axis=1), 99)), 1e-6)
    return np.clip(rgb / white, 0.0, 1.0) ** (1 / 2.2)


def draw(ax, positions: np.ndarray, triangles: np.ndarray, colours: np.ndarray, title: str) -> None:
    from matplotlib.collections import PolyCollection

    tri = positions[triangles]  # (T, 3, 3)
    normal_z = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2]
    front = normal_z > 0  # seen from +z: drop triangles facing away
    order = np.argsort(tri[front, :, 2].mean(axis=1))  # painter's algorithm: far (small z) first
    faces = tri[front][order][:, :, :2]
    face_colours = colours[triangles[front][order]].mean(axis=1)
    ax.add_collection(PolyCollection(faces, facecolors=face_colours, edgecolors="face", linewidths=0.1))
    ax.set_xlim(positions[:, 0].min(), positions[:, 0].max())
    ax.set_ylim(positions[:, 1].min(), positions[:, 1].max())
    ax.set_aspect("equal")
    ax.set_axis_off()
    ax.set_title(title, color="white")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", default=str(DATA / "meshes" / "bun_zipper.ply"))
    ap.add_argument("--level", type=int, default=3, help="direction cells: 6 * 4**level (default 3)")
    ap.add_argument("--bounces", type=int, default=4)
    ap.add_argument("--albedo", type=float, nargs=3, default=(0.8, 0.75, 0.7))
    ap.add_argument("--probes", nargs="+", default=[str(DATA / "envmaps" / p) for p in PROBES])
    ap.add_argument("--out", default="relight.png")
    args = ap.parse_args(argv)

    device = pprt.default_device()
    print(f"pprt {'.'.join(map(str, pprt.library_version()))} on {device.name}")
    scene = pprt.Scene.load(args.mesh, albedo=args.albedo)
    print(f"{Path(args.mesh).name}: {scene.vertex_count} vertices, {scene.triangle_count} triangles")

    def on_level(transport: pprt.Transport, info: pprt.LevelInfo) -> None:
        print(f"  level {info.level}: {info.cells:6d} cells, {info.bounces} bounces, "
              f"{info.rays_traced} rays, published at {info.published_ms / 1000:.2f} s")

    start = time.perf_counter()
    try:
        transport = pprt.bake(scene, level=args.level, bounces=args.bounces, on_level=on_level)
    except KeyboardInterrupt:
        print("bake cancelled", file=sys.stderr)
        return 130
    print(f"baked {transport} in {time.perf_counter() - start:.1f} s")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    positions, triangles = transport.positions, transport.triangles
    fig, axes = plt.subplots(1, len(args.probes), figsize=(5 * len(args.probes), 5), dpi=120, facecolor="#1e1e1e")
    axes = np.atleast_1d(axes)
    for ax, probe in zip(axes, args.probes):
        env = pprt.Environment.load(probe)
        t0 = time.perf_counter()
        rgb = transport.relight(env)
        print(f"relit under {Path(probe).name} ({env.layout}) in {1000 * (time.perf_counter() - t0):.1f} ms, "
              f"mean radiance {rgb.mean(axis=0).round(3)}")
        draw(ax, positions, triangles, tone_map(rgb), Path(probe).stem)
    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
