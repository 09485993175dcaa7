"""Ctrl-C cancels a bake cleanly and leaves the library usable."""

import os
import signal
import threading
import time

import pytest

import pprt
from conftest import data_file


@pytest.fixture(scope="module")
def big_scene(device):
    # the full bunny (36k vertices) at level 4: over ten seconds of baking on two cores
    return pprt.Scene.load(data_file("meshes", "bun_zipper.ply"), device=device)


def interrupt_after(seconds: float) -> threading.Timer:
    timer = threading.Timer(seconds, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    return timer


@pytest.mark.parametrize("progressive", [False, True])
def test_ctrl_c_cancels_the_bake(big_scene, progressive):
    handler = signal.getsignal(signal.SIGINT)
    levels = []
    timer = interrupt_after(0.5)
    start = time.perf_counter()
    try:
        with pytest.raises(KeyboardInterrupt) as info:
            pprt.bake(
                big_scene,
                level=4,
                progressive=progressive,
                on_level=(lambda t, i: levels.append(i.level)) if progressive else None,
            )
    finally:
        timer.cancel()
    elapsed = time.perf_counter() - start
    # stopped early by the library's cancel, not after finishing
    assert isinstance(info.value.__cause__, pprt.Cancelled)
    assert elapsed < 3.0, f"the bake took {elapsed:.1f} s to stop"
    assert 4 not in levels
    assert signal.getsignal(signal.SIGINT) is handler  # restored
    # the library is usable afterwards, and Ctrl-C outside bakes is Python's again
    assert pprt.bake(big_scene, level=0).level == 0
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1)


def test_ctrl_c_in_a_worker_thread_bake_is_left_to_python(device):
    """Outside the main thread no handler is installed; the bake simply completes."""
    scene = pprt.Scene.load(data_file("meshes", "bun_zipper_res4.ply"), device=device)
    result = {}
    th = threading.Thread(target=lambda: result.setdefault("t", pprt.bake(scene, level=2)))
    th.start()
    th.join()
    assert result["t"].level == 2


def test_sigint_is_seen_from_library_threads():
    """While the main thread sits in the library, a callback on another thread sees Ctrl-C (through
    the wakeup fd: Python-level handlers only run on the main thread, between bytecodes)."""
    from pprt._core import _InterruptGuard

    result = {}
    with _InterruptGuard() as guard:

        def callback_thread():
            signal.pthread_kill(threading.get_ident(), signal.SIGINT)
            deadline = time.monotonic() + 5
            while not guard.check() and time.monotonic() < deadline:
                time.sleep(0.001)
            result["seen"] = guard.interrupted

        th = threading.Thread(target=callback_thread)
        th.start()
        th.join()  # the main thread runs no bytecode (so no Python signal handler) until it returns
    assert result["seen"] is True
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_example_script(tmp_path):
    """examples/relight.py end to end, on the small bunny."""
    pytest.importorskip("matplotlib")
    import runpy
    import sys

    from conftest import REPO

    out = tmp_path / "relight.png"
    argv = sys.argv
    sys.argv = ["relight.py", "--mesh", str(data_file("meshes", "bun_zipper_res4.ply")), "--level", "1",
                "--out", str(out)]
    try:
        with pytest.raises(SystemExit) as info:
            runpy.run_path(str(REPO / "examples" / "relight.py"), run_name="__main__")
    finally:
        sys.argv = argv
    assert info.value.code == 0
    assert out.stat().st_size > 10000
