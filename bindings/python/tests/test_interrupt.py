"""Ctrl-C cancels a bake cleanly and leaves the library usable."""

import os
import signal
import threading
import time

import pytest

import pprt
from conftest import REPO, bumpy, data_file, write_ply, write_sky


@pytest.fixture(scope="module")
def big_scene(device):
    # bumpy(6) on a ground plane (40,962 + 625 vertices) at level 4: far more than the test's seconds
    # of baking on two cores
    return pprt.Scene.from_arrays(*bumpy(6), device=device)


@pytest.fixture(autouse=True)
def python_handles_sigint():
    """These tests are about Ctrl-C under Python's own SIGINT handler. A test runner started in the
    background by a non-interactive shell inherits SIGINT ignored (and Python then installs no
    handler, so pprt rightly leaves SIGINT alone): give each test Python's default, as at a terminal."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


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
    scene = pprt.Scene.from_arrays(*bumpy(2), device=device)
    result = {}
    th = threading.Thread(target=lambda: result.setdefault("t", pprt.bake(scene, level=2)))
    th.start()
    th.join()
    assert result["t"].level == 2


def test_sigint_is_seen_from_library_threads():
    """While the main thread sits in the library, a callback on another thread sees Ctrl-C (through
    the wakeup fd: Python-level handlers only run on the main thread, between bytecodes)."""
    from pprt._bake import _InterruptGuard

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


def run_example(args: list[str]) -> int:
    import runpy
    import sys

    argv = sys.argv
    sys.argv = ["relight.py", *args]
    try:
        with pytest.raises(SystemExit) as info:
            runpy.run_path(str(REPO / "examples" / "relight.py"), run_name="__main__")
    finally:
        sys.argv = argv
    return info.value.code


def test_example_script(tmp_path):
    """examples/relight.py end to end, on a written mesh and two written probes."""
    pytest.importorskip("matplotlib")
    mesh = write_ply(tmp_path / "bumpy.ply", *bumpy(2))
    probes = [write_sky(tmp_path / "cross.pfm", "cross"), write_sky(tmp_path / "probe.pfm", "probe")]
    out = tmp_path / "relight.png"
    assert run_example(["--mesh", str(mesh), "--level", "1", "--probes", *map(str, probes), "--out", str(out)]) == 0
    assert out.stat().st_size > 10000


@pytest.mark.data
def test_example_script_on_the_public_data(tmp_path):
    """examples/relight.py with its default probes (the public crosses), on the small bunny."""
    pytest.importorskip("matplotlib")
    for probe in ("rnl_cross.hdr", "grace_cross.hdr"):
        data_file("envmaps", probe)  # skipped without the data folder, failed without the file
    out = tmp_path / "relight.png"
    mesh = data_file("meshes", "bun_zipper_res4.ply")
    assert run_example(["--mesh", str(mesh), "--level", "1", "--out", str(out)]) == 0
    assert out.stat().st_size > 10000
