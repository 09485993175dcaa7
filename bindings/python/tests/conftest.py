"""Shared fixtures and helpers: the default pprt device, a pyopencl queue on PoCL, procedural meshes
and environment maps written by the tests, and the real-data suite's paths.

The core suite stands on its own: every mesh and map it needs is made here (bumpy, write_ply,
write_pfm, sky) or is one of the small fixtures under tests/corpus/good. Tests that read the public
files under PPRT_DATA_DIR are marked ``@pytest.mark.data`` and reach them through data_file(); when
the data folder is absent they are skipped, saying so. With PPRT_NO_SKIP=1 (CI, which has the data)
every skip -- a data test's, a pytest.importorskip's, a missing PoCL's -- is reported as a failure.
"""

import os
from pathlib import Path

# PoCL reads this when it initialises; keep the suite polite on small shared machines.
os.environ.setdefault("POCL_MAX_PTHREAD_COUNT", "2")

import numpy as np
import pytest

import pprt

REPO = Path(__file__).resolve().parents[3]
CORPUS = REPO / "tests" / "corpus" / "good"
DATA = Path(os.environ.get("PPRT_DATA_DIR") or (REPO.parent / "shared" / "data"))
NO_SKIP = os.environ.get("PPRT_NO_SKIP") == "1"


# ---- the real-data suite and the no-skips mode --------------------------------------------------


def pytest_configure(config):
    config.addinivalue_line("markers", "data: reads the public files under PPRT_DATA_DIR")
    if NO_SKIP:
        # a module skipped at collection (pytest.importorskip) fails, and the other modules still run
        config.option.continue_on_collection_errors = True


def _no_data_reason(item=None) -> str:
    # the test's name in the reason, so that -rs lists every data test (it folds equal reasons)
    who = f"{item.nodeid}: " if item is not None else ""
    return f"{who}data test, and the public data folder {DATA} is absent (set PPRT_DATA_DIR to it)"


_current_item = None


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    global _current_item
    _current_item = item
    if item.get_closest_marker("data") is not None and not DATA.is_dir():
        pytest.skip(_no_data_reason(item))


def data_file(*parts: str) -> Path:
    """A file of the public data, for tests marked @pytest.mark.data only. The folder absent: the
    test is skipped (a failure under PPRT_NO_SKIP=1). The folder there but the file not: a failure."""
    if _current_item is not None and _current_item.get_closest_marker("data") is None:
        pytest.fail(f"{_current_item.nodeid} reads the public data ({'/'.join(parts)}) but is not marked "
                    "@pytest.mark.data: the core suite must stand on its own")
    if not DATA.is_dir():
        pytest.skip(_no_data_reason(_current_item))
    path = DATA.joinpath(*parts)
    if not path.exists():
        pytest.fail(f"{path} not found, though the data folder {DATA} is there")
    return path


def _skip_reason(rep) -> str:
    if isinstance(rep.longrepr, tuple) and len(rep.longrepr) == 3:
        return str(rep.longrepr[2])
    return str(rep.longrepr)


def _skip_to_failure(rep, what: str) -> None:
    rep.outcome = "failed"
    rep.longrepr = f"PPRT_NO_SKIP=1: {what} was skipped, which counts as a failure: {_skip_reason(rep)}"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    if NO_SKIP and rep.skipped and not hasattr(rep, "wasxfail"):
        _skip_to_failure(rep, item.nodeid)


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    # a module-level pytest.importorskip skips the whole module at collection
    outcome = yield
    rep = outcome.get_result()
    if NO_SKIP and rep.skipped:
        _skip_to_failure(rep, collector.nodeid or "collection")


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


def plane(half_size: float = 3.0, n: int = 24):
    """An n x n grid of quads on y = 0, |x|, |z| <= half_size, normal +y (counter-clockwise seen from
    above): pprt_test::plane in tests/shapes.cpp, vertex for vertex."""
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    p = np.zeros(((n + 1) ** 2, 3))
    p[:, 2] = (-half_size + 2 * half_size * i / n).ravel()  # u = z
    p[:, 0] = (-half_size + 2 * half_size * j / n).ravel()  # w = x
    i, j = i[:n, :n].ravel(), j[:n, :n].ravel()
    a = i * (n + 1) + j
    b, d = a + (n + 1), a + 1
    c = b + 1
    t = np.stack([np.stack([a, b, c], 1), np.stack([a, c, d], 1)], 1).reshape(-1, 3)
    return p, t


def bumpy(subdivisions: int, ground: bool = True):
    """pprt_test::bumpy (tests/shapes.cpp): a unit icosphere (10 * 4**s + 2 vertices) displaced
    radially by smooth bumps, so it shadows and lights itself, and (ground) standing on a plane
    just below it (plane vertices first, as the C++ merge puts them). float32 positions, uint32
    triangles, counter-clockwise seen from outside."""
    p, t = icosphere(subdivisions)
    p = p.astype(np.float32).astype(np.float64)  # the C++ keeps the sphere in float first
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    r = 1 + 0.18 * np.sin(5 * x + 1) * np.sin(4 * y + 2) * np.sin(3 * z + 0.5) + 0.08 * np.cos(9 * x - 7 * z) * np.sin(6 * y)
    p = (p * r[:, None]).astype(np.float32)
    if ground:
        g, gt = plane(3.0, 24)
        g[:, 1] = min(0.0, float(p[:, 1].min())) - 0.01
        p = np.concatenate([g.astype(np.float32), p])
        t = np.concatenate([gt, t + len(g)])
    return p, t.astype(np.uint32)


def write_ply(path, positions, triangles) -> Path:
    """An ASCII PLY of the mesh (positions exact: 9 significant digits round-trip a float32)."""
    path = Path(path)
    positions, triangles = np.asarray(positions, np.float32), np.asarray(triangles, np.int64)
    with open(path, "w") as f:
        f.write(f"ply\nformat ascii 1.0\nelement vertex {len(positions)}\nproperty float x\nproperty float y\n"
                f"property float z\nelement face {len(triangles)}\nproperty list uchar int vertex_indices\nend_header\n")
        np.savetxt(f, positions, fmt="%.9g")
        np.savetxt(f, np.column_stack([np.full(len(triangles), 3), triangles]), fmt="%d")
    return path


def write_pfm(path, rgb) -> Path:
    """A colour PFM of an (h, w, 3) image given top row first: little-endian float32 rows, bottom to top."""
    path = Path(path)
    rgb = np.asarray(rgb, np.float32)
    h, w, _ = rgb.shape
    with open(path, "wb") as f:
        f.write(f"PF\n{w} {h}\n-1.0\n".encode())
        f.write(np.ascontiguousarray(rgb[::-1], dtype="<f4").tobytes())
    return path


SKY_SIZES = {"cross": (96, 128), "latlong": (128, 64), "probe": (64, 64)}  # (w, h) by aspect: 3:4, 2:1, 1:1
# a bright spot well inside a used part of each layout (the cross's left face, the probe's disc)
SKY_SPOTS = {"cross": (0.17, 0.37), "latlong": (0.3, 0.35), "probe": (0.36, 0.42)}


def sky(layout: str = "cross", variant: int = 0):
    """An (h, w, 3) environment image whose aspect names the layout: smooth colour gradients over the
    whole image plus one bright spot, so it has structure at every direction scale and turning it
    changes its projection. Variants differ in gradients and spot."""
    w, h = SKY_SIZES[layout]
    v, u = np.meshgrid((np.arange(h) + 0.5) / h, (np.arange(w) + 0.5) / w, indexing="ij")
    k = 1 + 0.5 * variant
    img = np.stack([0.2 + 0.8 * u**k, 0.3 + 0.5 * (1 - v) ** k, 0.4 + 0.3 * np.sin(2 * np.pi * (u + v / k)) ** 2], -1)
    su, sv = SKY_SPOTS[layout]
    su = su + 0.07 * variant if layout != "cross" else su
    sv = sv + 0.05 * variant
    img += np.array([30.0, 24.0, 12.0 + 6 * variant]) * np.exp(-((u - su) ** 2 + (v - sv) ** 2) / (2 * 0.03**2))[..., None]
    return img.astype(np.float32)


def write_sky(path, layout: str = "cross", variant: int = 0) -> Path:
    return write_pfm(path, sky(layout, variant))


@pytest.fixture(scope="session")
def sky_files(tmp_path_factory):
    """Written maps: {"cross", "cross2", "latlong", "probe"} -> path (two different crosses)."""
    d = tmp_path_factory.mktemp("skies")
    return {
        "cross": write_sky(d / "cross.pfm", "cross", 0),
        "cross2": write_sky(d / "cross2.pfm", "cross", 1),
        "latlong": write_sky(d / "latlong.pfm", "latlong", 0),
        "probe": write_sky(d / "probe.pfm", "probe", 0),
    }


@pytest.fixture(scope="session")
def small_ply(tmp_path_factory) -> Path:
    """bumpy(2) on its ground plane (162 + 625 vertices), written as an ASCII PLY."""
    return write_ply(tmp_path_factory.mktemp("meshes") / "bumpy2.ply", *bumpy(2))


@pytest.fixture(scope="session")
def small_transport(device, small_ply) -> pprt.Transport:
    """bumpy(2) on a ground plane at level 2, loaded from a written PLY: occlusion and
    interreflection (the bumps shadow each other and the plane), quick to bake."""
    scene = pprt.Scene.load(small_ply, albedo=(0.8, 0.6, 0.4), device=device)
    return pprt.bake(scene, level=2)
