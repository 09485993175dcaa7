"""pprt.view: the viewer's server for a scene built in Python (the page itself is tested in a
browser by tests/view/test_view_browser.py)."""

import json
import socket
import threading
import urllib.error
import urllib.request

import numpy as np
import pytest

import pprt
from conftest import bumpy


def _get(url):
    try:
        with urllib.request.urlopen(url, timeout=30) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


def _serve(scene, **kw):
    """Starts pprt.view on a thread; returns (url, stop event, thread, errors)."""
    got, stop, errors = {}, threading.Event(), []
    ready = threading.Event()

    def on_url(url):
        got["url"] = url
        ready.set()

    def run():
        try:
            pprt.view(scene, port=0, open_browser=False, on_url=on_url, stop=stop, **kw)
        except Exception as e:  # noqa: BLE001 (checked by the caller)
            errors.append(e)
        finally:
            ready.set()

    t = threading.Thread(target=run)
    t.start()
    assert ready.wait(120)
    return got.get("url"), stop, t, errors


def test_view_serves_a_python_scene(device, tmp_path):
    scene = pprt.Scene.from_arrays(*bumpy(2), device=device)
    env = pprt.Environment.constant((0.2, 0.5, 1.0), device=device)
    url, stop, t, errors = _serve(scene, env=[env], level=1, output=tmp_path / "T.pprt")
    try:
        assert url and url.startswith("http://127.0.0.1:"), errors
        for _ in range(600):
            state = json.loads(_get(url + "api/state")[1])
            if not state["bake"]["running"]:
                break
            threading.Event().wait(0.1)
        assert [l["level"] for l in state["levels"]] == [0, 1] and state["envs"][0]["name"].startswith("constant")
        status, body = _get(url + "api/radiance?level=1&env=0&rotate=0")
        assert status == 200
        rgb = np.frombuffer(body, dtype="<f4").reshape(-1, 3)
        assert rgb.shape[0] == state["vertices"] and np.all(np.isfinite(rgb)) and rgb.max() > 0
        # A constant light: blue is 5x red everywhere (the albedo is grey).
        lit = rgb[:, 0] > 1e-4
        assert np.allclose(rgb[lit, 2], 5 * rgb[lit, 0], rtol=1e-3)
        assert _get(url + "api/radiance?level=2&env=0&rotate=0")[0] == 404  # not baked
    finally:
        stop.set()
        t.join(120)
    assert not t.is_alive() and errors == []
    assert (tmp_path / "T.L0.pprt").exists() and (tmp_path / "T.L1.pprt").exists() and (tmp_path / "T.pprt").exists()


def test_view_port_in_use_raises(device):
    scene = pprt.Scene.from_arrays(*bumpy(1), device=device)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        with pytest.raises(pprt.Error) as e:
            pprt.view(scene, port=port, level=0, open_browser=False)
    assert e.value.code == pprt.ErrorCode.IO and f"127.0.0.1:{port}" in e.value.message


def test_default_scene_bleeds_colour(device):
    """The embedded scene's backdrop and floor take the red ball's colour near it (interreflection)."""
    scene = pprt.default_scene(device)
    albedo = scene.albedo
    assert albedo.shape == (scene.vertex_count, 3) and len(np.unique(albedo.round(3), axis=0)) >= 4
    rgb = pprt.bake(scene, level=1).relight(pprt.Environment.constant(1.0, device=device))
    p = scene.positions
    wall = np.abs(p[:, 2] - p[:, 2].min()) < 1e-5

    def redness(mask):
        c = rgb[mask].mean(axis=0)
        return c[0] / c[2]

    near = wall & (np.abs(p[:, 0] + 0.55) < 0.15) & (np.abs(p[:, 1] - 0.45) < 0.15)
    far = wall & (np.abs(p[:, 0] - 1.8) < 0.15) & (np.abs(p[:, 1] - 0.45) < 0.15)
    assert near.sum() > 10 and far.sum() > 3
    # Grey-ish wall (R/B of its albedo 1.07) under a white sky: redder behind the ball.
    assert redness(near) > 1.15 * redness(far), (redness(near), redness(far))


def test_view_errors_are_the_first_since_the_last_query():
    """pprtGetViewError keeps the first error since the last query and clears it (as pprtGetDeviceError)."""
    from ctypes import POINTER, byref, c_char_p, c_void_p

    from pprt._view import _library

    lib = _library()
    out = c_void_p()
    assert lib.pprtNewViewDefaultScene(None, byref(out)) == pprt.ErrorCode.INVALID_ARGUMENT
    assert lib.pprtNewViewDefaultScene(c_void_p(1), POINTER(c_void_p)()) == pprt.ErrorCode.INVALID_ARGUMENT
    message = c_char_p()
    assert lib.pprtGetViewError(byref(message)) == pprt.ErrorCode.INVALID_ARGUMENT
    assert message.value == b"device is NULL"  # the first, not the later "scene (out) is NULL"
    assert lib.pprtGetViewError(byref(message)) == pprt.ErrorCode.NONE
    assert message.value is None
