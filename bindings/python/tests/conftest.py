"""Shared fixtures: the default pprt device, a pyopencl queue on PoCL, meshes and data paths."""

import os
from pathlib import Path

# PoCL reads this when it initialises; keep the suite polite on small shared machines.
os.environ.setdefault("POCL_MAX_PTHREAD_COUNT", "2")

import numpy as np
import pytest

import pprt

REPO = Path(__file__).resolve().parents[3]
DATA = Path(os.environ.get("PPRT_DATA_DIR") or (REPO.parent / "shared" / "data"))


def data_file(*parts: str) -> Path:
    path = DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"{path} not found (set PPRT_DATA_DIR)")
    return path


@pytest.fixture(scope="session")
def device() -> pprt.Device:
    return pprt.default_device()


def _pocl_queue():
    cl = pytest.importorskip("pyopencl")
    if os.environ.get("PYOPENCL_CTX"):
        ctx = cl.create_some_context(interactive=False)
    else:
        platforms = [p for p in cl.get_platforms() if "Portable Computing Language" in p.name]
        if not platforms:
            pytest.skip("no PoCL platform")
        ctx = cl.Context(platforms[0].get_devices()[:1])
    return cl.CommandQueue(ctx)


@pytest.fixture(scope="session")
def cl_queue():
    """A pyopencl queue of our own (PYOPENCL_CTX, else the PoCL platform)."""
    return _pocl_queue()


@pytest.fixture(scope="session")
def cl_device(cl_queue) -> pprt.Device:
    """A pprt device sharing cl_queue."""
    return pprt.Device.from_queue(cl_queue)


def octahedron():
    p = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float32)
    t = np.array(
        [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]], dtype=np.uint32
    )
    return p, t


def icosphere(subdivisions: int = 1):
    """A unit icosphere (convex), counter-clockwise seen from outside."""
    g = (1 + 5**0.5) / 2
    p = [[-1, g, 0], [1, g, 0], [-1, -g, 0], [1, -g, 0], [0, -1, g], [0, 1, g],
         [0, -1, -g], [0, 1, -g], [g, 0, -1], [g, 0, 1], [-g, 0, -1], [-g, 0, 1]]
    f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
         [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
         [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    p = [list(np.array(v) / np.linalg.norm(v)) for v in p]
    for _ in range(subdivisions):
        cache = {}

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = np.array(p[a]) + np.array(p[b])
                p.append(list(m / np.linalg.norm(m)))
                cache[key] = len(p) - 1
            return cache[key]

        nf = []
        for a, b, c in f:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            nf += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        f = nf
    return np.array(p, dtype=np.float64), np.array(f, dtype=np.int64)


@pytest.fixture(scope="session")
def small_transport(device) -> pprt.Transport:
    """The low-res bunny (453 vertices) at level 2: occlusion and interreflection, quick to bake."""
    scene = pprt.Scene.load(data_file("meshes", "bun_zipper_res4.ply"), albedo=(0.8, 0.6, 0.4), device=device)
    return pprt.bake(scene, level=2)
