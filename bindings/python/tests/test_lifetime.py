"""Reference counts: no leak over 1,000 calls, objects outliving each other in any order."""

import gc
import itertools
import os
import tracemalloc

import numpy as np
import pytest

import pprt
from conftest import octahedron


def rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def no_growth(fn, calls=1000, warmup=100, rss_limit=8 << 20, py_limit=256 << 10):
    for _ in range(warmup):
        fn()
    gc.collect()
    tracemalloc.start()
    py0 = tracemalloc.get_traced_memory()[0]
    rss0 = rss_bytes()
    for _ in range(calls):
        fn()
    gc.collect()
    py1 = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    rss1 = rss_bytes()
    assert py1 - py0 < py_limit, f"Python heap grew by {py1 - py0} bytes over {calls} calls"
    assert rss1 - rss0 < rss_limit, f"RSS grew by {rss1 - rss0} bytes over {calls} calls"


def test_host_relight_does_not_leak(small_transport, device):
    env = pprt.Environment.constant((1, 1, 1), device=device)
    no_growth(lambda: small_transport.relight(env))


def test_device_relight_does_not_leak(cl_queue, cl_device):
    cla = pytest.importorskip("pyopencl.array")
    p, t = octahedron()
    transport = pprt.bake(pprt.Scene.from_arrays(p, t, device=cl_device), level=2)
    light = cla.zeros(cl_queue, (4, transport.cell_count, 3), np.float32)
    out = cla.empty(cl_queue, (transport.vertex_count, 3), np.float32)

    def once():
        transport.relight(light[1], out=out)

    no_growth(once)
    cl_queue.finish()


def test_handles_do_not_leak(device):
    p, t = octahedron()

    def once():
        scene = pprt.Scene.from_arrays(p, t, device=device)
        env = pprt.Environment.constant(0.5, device=device)
        scene.positions, env.project(0)
        scene.close()
        del env

    no_growth(once)


def test_as_cl_buffer_does_not_leak(small_transport):
    pytest.importorskip("pyopencl")
    no_growth(lambda: small_transport.as_cl_buffer())


def test_small_bakes_do_not_leak(device):
    p, t = octahedron()
    scene = pprt.Scene.from_arrays(p, t, device=device)
    no_growth(lambda: pprt.bake(scene, level=1), calls=200, warmup=20)


@pytest.mark.parametrize("order", list(itertools.permutations(["device", "scene", "transport", "env"])))
def test_release_in_any_order(order):
    p, t = octahedron()
    objs = {"device": pprt.Device()}
    objs["scene"] = pprt.Scene.from_arrays(p, t, albedo=0.5, device=objs["device"])
    objs["transport"] = pprt.bake(objs["scene"], level=1)
    objs["env"] = pprt.Environment.constant(2.0, device=objs["device"])
    transport, env = objs["transport"], objs["env"]
    for i, name in enumerate(order):
        objs.pop(name).close()
        gc.collect()
        left = set(objs)
        if {"transport", "env"} <= left:  # the survivors still work without the released ones
            np.testing.assert_allclose(transport.relight(env), 1.0, atol=1e-5)
        elif "transport" in left:
            assert transport.to_numpy().shape == (1, 6, 24)
    for obj in (transport, env):
        assert obj.closed
        with pytest.raises(pprt.Error) as info:
            obj.level if obj is transport else obj.project(0)
        assert info.value.code == pprt.ErrorCode.INVALID_OPERATION


def test_garbage_collection_in_any_order():
    p, t = octahedron()
    device = pprt.Device()
    scene = pprt.Scene.from_arrays(p, t, device=device)
    transport = pprt.bake(scene, level=0)
    del device, scene
    gc.collect()
    assert transport.relight(pprt.Environment.constant(1.0, device=transport.device)).shape == (6, 3)
    with transport as t2:
        assert t2.level == 0
    assert transport.closed
