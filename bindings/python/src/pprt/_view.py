"""pprt.view: watch a scene relight as its progressive bake refines, in a browser.

ctypes over libpprt_view (include/pprt/pprt_view.h), found next to libpprt (``$PPRT_VIEW_LIBRARY``
first, for a build tree). The page and its server are the library's, as for ``pprt view``.
"""

from __future__ import annotations

import ctypes
import glob
import os
import threading
import webbrowser
from ctypes import CFUNCTYPE, POINTER, Structure, byref, c_char_p, c_int, c_size_t, c_void_p
from typing import Callable, List, Optional, Sequence, Union

from ._device import Device
from ._environment import Environment
from ._errors import Error, _bad
from ._handle import PathLike, _path
from ._lib import library_path
from ._scene import Scene

__all__ = ["view", "default_scene"]

URL_CALLBACK = CFUNCTYPE(None, c_void_p, c_char_p)
STOP_CALLBACK = CFUNCTYPE(c_int, c_void_p)


class _ViewOptions(Structure):
    """PPRTViewOptions."""

    _fields_ = [
        ("envs", POINTER(c_void_p)),
        ("envNames", POINTER(c_char_p)),
        ("numEnvs", c_size_t),
        ("level", c_int),
        ("bounces", c_int),
        ("port", c_int),
        ("output", c_char_p),
        ("threeDir", c_char_p),
        ("onUrl", URL_CALLBACK),
        ("shouldStop", STOP_CALLBACK),
        ("user", c_void_p),
    ]


_view_lib = None


def _library():
    """libpprt_view, loaded on first use (so `import pprt` works without it)."""
    global _view_lib
    if _view_lib is None:
        path = os.environ.get("PPRT_VIEW_LIBRARY")
        if not path:
            here = os.path.dirname(os.path.abspath(library_path))
            found = sorted(glob.glob(os.path.join(here, "libpprt_view.so*")))
            if not found:
                raise ImportError(
                    f"pprt: libpprt_view.so not found next to {library_path} (reinstall with "
                    "`pip install ./bindings/python`, or point $PPRT_VIEW_LIBRARY at a built libpprt_view.so.N)"
                )
            path = found[0]
        lib = ctypes.CDLL(path)
        lib.pprtViewOptionsDefaults.restype = None
        lib.pprtViewOptionsDefaults.argtypes = [POINTER(_ViewOptions)]
        lib.pprtServeView.restype = c_int
        lib.pprtServeView.argtypes = [c_void_p, c_void_p, POINTER(_ViewOptions)]
        lib.pprtNewViewDefaultScene.restype = c_int
        lib.pprtNewViewDefaultScene.argtypes = [c_void_p, POINTER(c_void_p)]
        lib.pprtGetViewError.restype = c_int
        lib.pprtGetViewError.argtypes = [POINTER(c_char_p)]
        _view_lib = lib
    return _view_lib


def _take_message(lib) -> str:
    """The calling thread's pending viewer error message (taken: the next query sees later ones)."""
    message = c_char_p()
    lib.pprtGetViewError(byref(message))
    return (message.value or b"").decode("utf-8", "replace")


def _check(code: int, lib) -> None:
    if code != 0:
        raise Error(code, _take_message(lib))


def default_scene(device: Optional[Device] = None) -> Scene:
    """The embedded scene that ``pprt view`` shows without a mesh (and ``pprt demo`` bakes)."""
    from ._device import _dev

    dev = _dev(device)
    lib = _library()
    out = c_void_p()
    _check(lib.pprtNewViewDefaultScene(dev._h, byref(out)), lib)
    return Scene._wrap(out.value, dev)


def view(
    scene: Optional[Scene] = None,
    env: Union[None, Environment, Sequence[Environment]] = None,
    *,
    level: int = 4,
    bounces: int = 8,
    port: int = 8000,
    output: Optional[PathLike] = None,
    open_browser: bool = True,
    on_url: Optional[Callable[[str], None]] = None,
    stop: Optional[threading.Event] = None,
) -> None:
    """Bakes ``scene`` progressively and serves the viewer's page on http://127.0.0.1:PORT/ until
    stopped (Ctrl-C, or ``stop`` set), as ``pprt view`` does.

    Args:
        scene: default: :func:`default_scene`.
        env: the lights the page offers (one or several); default: the embedded sky.
        level: last level; bounces: IR bounce cap; port: 0 for any free port.
        output: also write the level files as ``pprt bake --progressive -o OUTPUT`` does.
        open_browser: open the page with :mod:`webbrowser`.
        on_url: called with the URL once the server listens.
        stop: an event that stops the server when set (from any thread).

    Raises:
        Error: IO for a port in use (naming it), INVALID_ARGUMENT for bad options, ...
    """
    if scene is None:
        scene = default_scene()
    envs: List[Environment] = [] if env is None else ([env] if isinstance(env, Environment) else list(env))
    for e in envs:
        if not isinstance(e, Environment):
            raise _bad(f"env must be pprt.Environment objects, not {type(e).__name__}")
    on_device = [e._on(scene.device) for e in envs]
    lib = _library()
    stop = stop or threading.Event()
    problems: List[BaseException] = []

    def url_cb(_user, url):
        text = url.decode()
        try:
            if on_url:
                on_url(text)
            else:
                print(f"pprt view: serving {text} (Ctrl-C to stop)", flush=True)
            if open_browser:
                webbrowser.open(text)
        except BaseException as e:  # noqa: BLE001 (no exception may cross into the library)
            problems.append(e)
            stop.set()

    url_c = URL_CALLBACK(url_cb)
    stop_c = STOP_CALLBACK(lambda _user: 1 if stop.is_set() else 0)
    opts = _ViewOptions()
    lib.pprtViewOptionsDefaults(byref(opts))
    env_array = (c_void_p * max(1, len(on_device)))(*[e._h for e in on_device])
    opts.envs = ctypes.cast(env_array, POINTER(c_void_p)) if on_device else None
    opts.numEnvs = len(on_device)
    opts.level, opts.bounces, opts.port = int(level), int(bounces), int(port)
    out_bytes = _path(output) if output is not None else None
    opts.output = out_bytes
    opts.onUrl = url_c
    opts.shouldStop = stop_c
    result: List[tuple] = []

    def serve() -> None:
        code = lib.pprtServeView(scene.device._h, scene._h, byref(opts))
        # The message is per thread: read it on this one.
        result.append((code, _take_message(lib) if code != 0 else ""))

    # The server runs on its own thread (ctypes drops the GIL), so Ctrl-C reaches this one.
    worker = threading.Thread(target=serve, daemon=True)
    worker.start()
    try:
        while worker.is_alive():
            worker.join(0.1)
    except KeyboardInterrupt:
        stop.set()
        worker.join()
    if result and result[0][0] != 0:
        raise Error(result[0][0], result[0][1])
    if problems:
        raise problems[0]
