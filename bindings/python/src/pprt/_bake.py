"""The bake: options, level and progress callbacks, and Ctrl-C handling while it runs."""

from __future__ import annotations

import inspect
import json
import os
import signal
import threading
from ctypes import byref, c_char_p, c_void_p
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple, Optional, Union

from ._device import Device
from ._errors import Cancelled, _bad, _check, _error
from ._lib import LEVEL_CALLBACK, PROGRESS_CALLBACK, BakeProgressC, lib
from ._scene import Scene
from ._transport import Transport


@dataclass(frozen=True)
class LevelInfo:
    """Sizes and timings of one published level (milliseconds from the bake's start)."""

    level: int
    cells: int
    bounces: int
    rays_traced: int
    rays_reused: int
    published_ms: float
    trace_ms: float
    ds_ms: float
    ir_ms: float


_INT_OPTIONS = {
    "level",
    "bounces",
    "progressive",
    "overlap",
    "threads",
}
_FLOAT_OPTIONS = {"threshold", "max_memory", "compress_keep"}
_STRING_OPTIONS = {"back_faces"}


class _InterruptGuard:
    """Turns Ctrl-C during a bake into a cancel.

    In the main thread, for the duration of the bake, SIGINT's Python handler only records the
    interrupt, and a wakeup fd lets callbacks on any thread see a SIGINT that arrived while the
    main thread sits in the library (Python handlers run only on the main thread, between bytecodes).
    """

    def __init__(self) -> None:
        self.interrupted = False
        self._active = False
        self._rfd: Optional[int] = None
        self._wfd: Optional[int] = None
        self._other = bytearray()

    def __enter__(self) -> "_InterruptGuard":
        if threading.current_thread() is not threading.main_thread():
            return self
        if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
            return self  # the caller handles SIGINT its own way (or ignores it)
        self._rfd, self._wfd = os.pipe()
        os.set_blocking(self._rfd, False)
        os.set_blocking(self._wfd, False)
        try:
            self._old_fd = signal.set_wakeup_fd(self._wfd, warn_on_full_buffer=False)
        except (ValueError, OSError):
            self._close_pipe()
            return self
        self._old_handler = signal.signal(signal.SIGINT, self._handler)
        self._active = True
        return self

    def _handler(self, signum: int, frame: Any) -> None:
        self.interrupted = True

    def check(self) -> bool:
        """True once Ctrl-C was pressed (callable from any thread holding the GIL)."""
        if not self.interrupted and self._rfd is not None:
            self._drain()
        return self.interrupted

    def _drain(self) -> None:
        try:
            while True:
                data = os.read(self._rfd, 512)  # type: ignore[arg-type]
                if not data:
                    break
                for b in data:
                    if b == signal.SIGINT:
                        self.interrupted = True
                    else:
                        self._other.append(b)
        except (BlockingIOError, OSError):
            pass

    def _close_pipe(self) -> None:
        for fd in (self._rfd, self._wfd):
            if fd is not None:
                os.close(fd)
        self._rfd = self._wfd = None

    def __exit__(self, *exc: Any) -> None:
        if not self._active:
            return
        signal.set_wakeup_fd(self._old_fd)
        self._drain()
        # A SIGINT delivered right before the handler is restored is still ours: its Python handler
        # runs at the next bytecode boundary, which is here.
        signal.signal(signal.SIGINT, self._old_handler)
        if self._other and self._old_fd != -1:  # hand other signals' wakeup bytes on
            try:
                os.write(self._old_fd, bytes(self._other))
            except OSError:
                pass
        self._close_pipe()
        self._active = False


class BakeProgress(NamedTuple):
    """Live counters of a running bake (``pprtGetBakeProgress``): rays traced so far in the level
    being traced, and the deepest IR bounce reached in the level being shaded, of the cap."""

    rays_traced: int
    bounce: int
    bounce_cap: int


def _takes_five(f: Callable) -> bool:
    """Whether ``f`` accepts a fifth positional argument (the live counters)."""
    try:
        params = list(inspect.signature(f).parameters.values())
    except (TypeError, ValueError):
        return False
    if any(p.kind is p.VAR_POSITIONAL for p in params):
        return False  # on_progress(*args): keep the four-argument form
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    return len(positional) >= 5


class _BakeState:
    def __init__(self, device: Device, on_level: Optional[Callable], on_progress: Optional[Callable], guard: _InterruptGuard):
        self.device = device
        self._dp = device._h
        self.on_level = on_level
        self.on_progress = on_progress
        self.guard = guard
        self.last: Optional[Transport] = None
        self.exception: Optional[BaseException] = None
        self.bake: Optional[int] = None  # the bake handle, for the live counters
        self.wants_live = on_progress is not None and _takes_five(on_progress)

    def _stop(self) -> bool:
        return self.exception is not None or self.guard.check()

    def level(self, user: Any, transport: Optional[int], info_p: Any) -> int:
        try:
            if self._stop():
                return 0
            _check(lib.pprtRetainTransport(transport), self._dp)
            t = Transport._wrap(transport, self.device)
            self.last = t
            if self.on_level is None:
                return 1
            i = info_p.contents
            info = LevelInfo(
                i.level, i.cells, i.bounces, i.raysTraced, i.raysReused, i.publishedMs, i.traceMs, i.dsMs, i.irMs
            )
            result = self.on_level(t, info)
            if self._stop():
                return 0
            return 0 if (result is not None and not result) else 1
        except BaseException as e:  # noqa: BLE001 - re-raised after the bake returns
            self.exception = e
            return 0

    def progress(self, user: Any, level: int, stage: Optional[bytes], done: float, total: float) -> int:
        try:
            if self._stop():
                return 0
            if self.on_progress is None:
                return 1
            args: list = [level, (stage or b"").decode(), done, total]
            if self.wants_live:
                p = BakeProgressC()
                _check(lib.pprtGetBakeProgress(self.bake, byref(p)), self._dp)
                args.append(BakeProgress(p.raysTraced, p.bounce, p.bounceCap))
            result = self.on_progress(*args)
            if self._stop():
                return 0
            return 0 if (result is not None and not result) else 1
        except BaseException as e:  # noqa: BLE001
            self.exception = e
            return 0


def bake(
    scene: Scene,
    level: int = 4,
    bounces: int = 8,
    threshold: float = 1e-3,
    *,
    progressive: Optional[bool] = None,
    on_level: Optional[Callable[[Transport, LevelInfo], Optional[bool]]] = None,
    on_progress: Optional[Callable[[int, str, float, float], Optional[bool]]] = None,
    **options: Union[int, float, bool, str],
) -> Transport:
    """Bakes the scene's transport (the GIL is released while the library works).

    Args:
        level: final level r (6 * 4**r direction cells).
        bounces: cap on interreflection bounces.
        threshold: stop bouncing when a bounce adds less than this fraction of the energy.
        progressive: compute and publish every level 0..level (default: on when ``on_level`` is given).
        on_level: ``on_level(transport, info)`` for every published level, on the baking thread; the
            transport is the level's own (keep it if you like). Return False to cancel.
        on_progress: ``on_progress(level, stage, done, total)`` with stage ``"trace"``, ``"ds"`` or
            ``"ir"``; may run on a library thread. Return False to cancel. A callable that takes a
            fifth argument also gets the live counters, a :class:`BakeProgress` (rays traced,
            bounce, bounce cap).
        **options: the library's other bake options: ``overlap``, ``threads`` (ints),
            ``max_memory`` (bytes), ``compress_keep`` (publish compact transports keeping this many
            Haar coefficients per vertex and channel, compressed as IR makes them) and ``back_faces``: which side of a hit surface reflects,
            ``"shading"`` (default: the shading normal's, as Mitsuba and pbrt) or ``"winding"`` (the
            triangle's winding: energy-conserving on closed, consistently wound meshes).

    Returns:
        The final level's :class:`Transport`, with the bake's JSON report in ``transport.report``.

    Raises:
        Cancelled: a callback returned False; ``.transport`` is the last published level (or None).
        KeyboardInterrupt: Ctrl-C, which cancels the bake cleanly (the library stays usable).
        Exception: whatever a callback raised (the bake is cancelled first).
        Error: the library failed.
    """
    if not isinstance(scene, Scene):
        raise _bad(f"scene must be a pprt.Scene, got {type(scene).__name__}")
    if progressive is None:
        progressive = on_level is not None
    ints: dict = {"level": level, "bounces": bounces, "progressive": progressive}
    floats: dict = {"threshold": threshold}
    strings: dict = {}
    for k, v in options.items():
        if k in _INT_OPTIONS:
            ints[k] = v
        elif k in _FLOAT_OPTIONS:
            floats[k] = v
        elif k in _STRING_OPTIONS:
            if not isinstance(v, str):
                raise _bad(f"bake option {k!r} must be a string, got {v!r}")
            strings[k] = v
        else:
            known = ", ".join(
                sorted((_INT_OPTIONS | _FLOAT_OPTIONS | _STRING_OPTIONS) - {"level", "bounces", "progressive", "threshold"})
            )
            raise TypeError(f"bake() got an unknown option {k!r} (known: {known})")

    dev = scene.device
    d = scene._dp
    handle = c_void_p()
    _check(lib.pprtNewBake(scene._h, byref(handle)), d)
    b = handle.value
    try:
        for k, v in ints.items():
            if isinstance(v, float) and not v.is_integer():
                raise _bad(f"bake option {k!r} must be an integer, got {v!r}")
            _check(lib.pprtSetBakeInt(b, k.encode(), int(v)), d)
        for k, v in floats.items():
            _check(lib.pprtSetBakeFloat(b, k.encode(), float(v)), d)
        for k, v in strings.items():
            _check(lib.pprtSetBakeString(b, k.encode(), v.encode()), d)
        guard = _InterruptGuard()
        state = _BakeState(dev, on_level, on_progress, guard)
        state.bake = b
        level_cb = LEVEL_CALLBACK(state.level)
        progress_cb = PROGRESS_CALLBACK(state.progress)
        _check(lib.pprtSetBakeLevelCallback(b, level_cb, None), d)
        _check(lib.pprtSetBakeProgressCallback(b, progress_cb, None), d)
        _check(lib.pprtCommitBake(b), d)
        out = c_void_p()
        with guard:
            code = lib.pprtExecuteBake(b, byref(out))
            err = _error(code, d) if code != 0 else None  # the message is per thread: fetch it now
        report = None
        if code == 0:
            transport = Transport._wrap(out.value, dev)
            js = c_char_p()
            if lib.pprtGetBakeReport(b, byref(js)) == 0 and js.value:
                try:
                    report = json.loads(js.value.decode())
                except ValueError:
                    report = None
            transport.report = report
        del level_cb, progress_cb  # the library no longer calls them (the bake is released below)
    finally:
        lib.pprtReleaseBake(b)

    if guard.interrupted:
        # __cause__: the library's Cancelled error when the bake stopped early (None: it had finished)
        raise KeyboardInterrupt("pprt: bake cancelled by Ctrl-C") from (err if isinstance(err, Cancelled) else None)
    if state.exception is not None:
        raise state.exception
    if err is not None:
        if isinstance(err, Cancelled):
            err.transport = state.last
        raise err
    state.last = None
    return transport
