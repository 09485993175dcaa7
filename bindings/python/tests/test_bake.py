"""Progressive bakes: level callbacks, progress callbacks, cancelling, the GIL."""

import threading
import time

import numpy as np
import pytest

import pprt
from conftest import bumpy


@pytest.fixture(scope="module")
def small_scene(device):
    """A small self-shadowing scene (bumpy(2) on a ground plane, 787 vertices), default albedo."""
    return pprt.Scene.from_arrays(*bumpy(2), device=device)


def test_on_level_publishes_every_level(small_scene, device):
    seen = []
    sky = pprt.Environment.constant(1.0, device=device)

    def on_level(transport, info):
        assert isinstance(info, pprt.LevelInfo)
        assert transport.level == info.level and transport.cell_count == info.cells == 6 * 4**info.level
        # the callback may call back into the library
        seen.append((info.level, transport, transport.relight(sky).mean()))

    final = pprt.bake(small_scene, level=3, on_level=on_level)
    assert [s[0] for s in seen] == [0, 1, 2, 3]
    # kept level transports stay valid after the bake
    for level, t, mean in seen:
        assert t.level == level and t.to_numpy().shape[2] == 6 * 4**level
    np.testing.assert_array_equal(seen[-1][1].to_numpy(), final.to_numpy())
    # the levels converge: the constant-sky radiance changes little between the finest two
    assert abs(seen[3][2] - seen[2][2]) < 0.05 * seen[3][2]
    assert [lv["level"] for lv in final.report["levels"]] == [0, 1, 2, 3]


def test_return_false_cancels(small_scene):
    levels = []

    def on_level(transport, info):
        levels.append(info.level)
        return info.level < 1

    with pytest.raises(pprt.Cancelled) as info:
        pprt.bake(small_scene, level=4, on_level=on_level)
    assert levels == [0, 1]
    assert info.value.code == pprt.ErrorCode.CANCELLED
    assert "cancelled" in info.value.message
    assert info.value.transport is not None and info.value.transport.level == 1
    # the library is fine afterwards
    assert pprt.bake(small_scene, level=1).level == 1


def test_progress_callback_and_cancel(small_scene):
    calls = []

    def on_progress(level, stage, done, total):
        calls.append((level, stage, done, total))

    pprt.bake(small_scene, level=2, on_progress=on_progress)
    stages = {c[1] for c in calls}
    assert "trace" in stages
    assert stages <= {"trace", "ds", "ir"}
    assert all(0 <= done <= total for _, _, done, total in calls)

    with pytest.raises(pprt.Cancelled):
        pprt.bake(small_scene, level=2, on_progress=lambda *a: False)


def test_progress_callback_with_live_counters(small_scene):
    seen = []

    def on_progress(level, stage, done, total, live):
        seen.append((stage, live))

    t = pprt.bake(small_scene, level=2, bounces=3, threshold=0, on_progress=on_progress)
    assert all(isinstance(live, pprt.BakeProgress) for _, live in seen)
    rays = [live.rays_traced for stage, live in seen if stage == "trace"]
    assert rays == sorted(rays)  # counts only grow within the one level
    assert 0 < rays[-1] <= t.report["levels"][0]["rays_traced"]
    ir = [live for stage, live in seen if stage == "ir"]
    assert ir and all(live.bounce_cap == 3 and 0 <= live.bounce <= 3 for live in ir)
    assert max(live.bounce for live in ir) >= 1


def test_exception_in_callback_cancels_and_propagates(small_scene):
    class Boom(Exception):
        pass

    def on_level(transport, info):
        raise Boom("from the callback")

    with pytest.raises(Boom):
        pprt.bake(small_scene, level=2, on_level=on_level)
    assert pprt.bake(small_scene, level=0).level == 0


def test_bake_options(small_scene):
    t = pprt.bake(small_scene, level=1, bounces=0, threshold=0.5, threads=1)
    assert t.bounces == 0
    assert t.report["threads"] == 1
    # The measurement switches are the C tools' (pprt_tools.h), not bake options.
    with pytest.raises(TypeError, match="skip_grey"):
        pprt.bake(small_scene, level=0, skip_grey=False)


def test_gil_is_released_during_a_bake(device):
    # bumpy(5) on its plane (10,867 vertices): a level-3 bake lasting well over 0.1 s
    scene = pprt.Scene.from_arrays(*bumpy(5), device=device)
    ticks = 0
    stop = threading.Event()

    def spin():
        nonlocal ticks
        while not stop.is_set():
            ticks += 1
            time.sleep(0.001)

    th = threading.Thread(target=spin)
    th.start()
    try:
        time.sleep(0.05)
        before = ticks
        start = time.perf_counter()
        pprt.bake(scene, level=3)
        elapsed = time.perf_counter() - start
        during = ticks - before
    finally:
        stop.set()
        th.join()
    # with the GIL held for the bake the thread could not have ticked while it ran
    assert elapsed > 0.1
    assert during > 10
