"""The Python face of the C API: thin, reference-counted wrappers, numpy in and out, pyopencl interop.

Every operation is one or more calls into libpprt; nothing is computed here. Each Python object
owns one library reference to its handle (dropped by :meth:`close`, by ``with``, or when the object
is garbage collected); the library's children retain their device, so objects may be released in
any order.
"""

from __future__ import annotations

import enum
import inspect
import json
import math
import os
import signal
import threading
import weakref
from ctypes import POINTER, byref, c_char_p, c_float, c_int64, c_uint32, c_void_p
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from ._lib import LEVEL_CALLBACK, PROGRESS_CALLBACK, BakeProgressC, lib

if TYPE_CHECKING:  # pragma: no cover
    import pyopencl
    import pyopencl.array

__all__ = [
    "BakeProgress",
    "ErrorCode",
    "Error",
    "Cancelled",
    "Device",
    "Scene",
    "Environment",
    "Transport",
    "LevelInfo",
    "bake",
    "default_device",
    "library_version",
]

ArrayLike = Any
PathLike = Union[str, "os.PathLike[str]"]
AlbedoLike = Union[None, float, Sequence[float], np.ndarray]


# ---- errors --------------------------------------------------------------------------------------


class ErrorCode(enum.IntEnum):
    """The library's ``PPRTError`` codes."""

    NONE = 0
    UNKNOWN = 1
    INVALID_ARGUMENT = 2
    INVALID_OPERATION = 3
    OUT_OF_MEMORY = 4
    UNSUPPORTED_DEVICE = 5
    CANCELLED = 6
    IO = 7
    OPENCL = 8
    KERNEL_BUILD = 9
    EMBREE = 10


class Error(RuntimeError):
    """An error reported by libpprt (or a bad argument found before calling it).

    Attributes:
        code: the :class:`ErrorCode` (an ``int`` if the library returned a code unknown here).
        name: the library's name for the code, e.g. ``"PPRT_ERROR_IO"``.
        message: the library's message (for bad arguments caught here: ours).
    """

    def __init__(self, code: int, message: str):
        try:
            self.code: Union[ErrorCode, int] = ErrorCode(code)
        except ValueError:
            self.code = int(code)
        self.name: str = lib.pprtGetErrorString(int(code)).decode()
        self.message: str = message
        super().__init__(f"{self.name}: {message}")


class Cancelled(Error):
    """A bake was cancelled (a callback returned False, or raised; see :func:`bake`).

    Attributes:
        transport: the last level the bake published before it was cancelled, or ``None``.
    """

    def __init__(self, code: int, message: str, transport: Optional["Transport"] = None):
        super().__init__(code, message)
        self.transport: Optional[Transport] = transport


def _error(code: int, device: Optional[int]) -> Error:
    """The exception for a failed call; device: the handle the library filed the message under."""
    raw = lib.pprtGetLastErrorMessage(device)
    message = raw.decode("utf-8", "replace") if raw else lib.pprtGetErrorString(code).decode()
    return (Cancelled if code == ErrorCode.CANCELLED else Error)(code, message)


def _check(code: int, device: Optional[int] = None) -> None:
    if code != 0:
        raise _error(code, device)


def _bad(message: str) -> Error:
    return Error(ErrorCode.INVALID_ARGUMENT, message)


def library_version() -> Tuple[int, int, int]:
    """The loaded libpprt's version as (major, minor, patch)."""
    v = int(lib.pprtGetVersion())
    return (v // 10000, (v // 100) % 100, v % 100)


# ---- handles -------------------------------------------------------------------------------------


def _release(fn: Callable[[int], int], ptr: int) -> None:
    fn(ptr)


class _Handle:
    """One library reference to a handle, dropped by close() or when the object is collected."""

    _release_fn: Callable[[int], int]
    _kind = "object"
    _device: "Device"
    _dp: int

    def _own(self, ptr: Optional[int]) -> None:
        if not ptr:
            raise Error(ErrorCode.UNKNOWN, f"libpprt returned a NULL {self._kind}")
        self._ptr: Optional[int] = ptr
        self._finalizer = weakref.finalize(self, _release, type(self)._release_fn, ptr)

    @property
    def _h(self) -> int:
        ptr = self.__dict__.get("_ptr")
        if not ptr:
            raise Error(ErrorCode.INVALID_OPERATION, f"this {self._kind} has been closed")
        return ptr

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has dropped this object's reference."""
        return not self.__dict__.get("_ptr")

    def _set_device(self, device: "Device") -> None:
        # The raw device handle stays valid while this object lives (the library's child retains
        # it), even if the Python Device is closed; errors are filed under it.
        self._device = device
        self._dp = device._h

    @property
    def device(self) -> "Device":
        """The device this object belongs to."""
        dev = self._device
        if dev.closed and not self.closed:
            dev = self._device = Device._retain(self._dp)
        return dev

    def close(self) -> None:
        """Drops this object's reference now (the library frees the object when none are left)."""
        if self.__dict__.get("_ptr"):
            self._ptr = None
            self._finalizer()

    def __enter__(self):
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _path(path: PathLike) -> bytes:
    return os.fsencode(os.fspath(path))


def _floats(a: np.ndarray):
    return a.ctypes.data_as(POINTER(c_float))


# ---- device --------------------------------------------------------------------------------------


def _config(config: Optional[str], **keys: Any) -> Optional[bytes]:
    parts = [config] if config else []
    for k, v in keys.items():
        if v is None:
            continue
        if isinstance(v, bool):
            v = int(v)
        parts.append(f"{k}={v}")
    return ",".join(parts).encode() if parts else None


class Device(_Handle):
    """An OpenCL device with its queue, Embree and compiled kernels.

    Args:
        config: the library's ``"key=value,..."`` string (keys: device, threads, verbose).
        device: an index or a substring of the OpenCL device name (default: ``$PPRT_DEVICE``,
            else the first PoCL CPU device).
        threads: Embree ray-tracing threads (0: all cores).
        verbose: log to stderr.
    """

    _release_fn = lib.pprtReleaseDevice
    _kind = "device"

    def __init__(
        self,
        config: Optional[str] = None,
        *,
        device: Union[str, int, None] = None,
        threads: Optional[int] = None,
        verbose: Optional[bool] = None,
    ):
        out = c_void_p()
        _check(lib.pprtNewDevice(_config(config, device=device, threads=threads, verbose=verbose), byref(out)))
        self._own(out.value)
        self._cl_queue: Any = None

    @classmethod
    def from_queue(
        cls,
        queue: "pyopencl.CommandQueue",
        config: Optional[str] = None,
        *,
        threads: Optional[int] = None,
        verbose: Optional[bool] = None,
    ) -> "Device":
        """A device that shares a pyopencl command queue (and so its context and device).

        The library retains the queue; every pprt call on this device enqueues on it, so pprt work
        and the caller's pyopencl work are ordered by the (in-order) queue. ``queue`` may also be
        a raw ``cl_command_queue`` address (an ``int``).
        """
        ptr = queue if isinstance(queue, int) else getattr(queue, "int_ptr", None)
        if not ptr:
            raise _bad(f"Device.from_queue needs a pyopencl.CommandQueue (or its int_ptr), got {type(queue).__name__}")
        self = cls.__new__(cls)
        out = c_void_p()
        _check(lib.pprtNewDeviceFromCLQueue(ptr, _config(config, threads=threads, verbose=verbose), byref(out)))
        self._own(out.value)
        self._cl_queue = None if isinstance(queue, int) else queue
        return self

    @classmethod
    def _retain(cls, ptr: int) -> "Device":
        """A new wrapper holding a new reference to an existing device handle."""
        _check(lib.pprtRetainDevice(ptr))
        self = cls.__new__(cls)
        self._own(ptr)
        self._cl_queue = None
        return self

    def _string(self, name: str) -> str:
        value = c_char_p()
        _check(lib.pprtGetDeviceString(self._h, name.encode(), byref(value)), self._h)
        return (value.value or b"").decode("utf-8", "replace")

    @property
    def name(self) -> str:
        """The OpenCL device name."""
        return self._string("name")

    @property
    def platform(self) -> str:
        """The OpenCL platform name."""
        return self._string("platform")

    @property
    def version(self) -> str:
        """The OpenCL device version string."""
        return self._string("version")

    @property
    def cl_queue_ptr(self) -> int:
        """The address of the device's ``cl_command_queue`` (not retained)."""
        q = c_void_p()
        _check(lib.pprtGetDeviceCLQueue(self._h, byref(q)), self._h)
        return int(q.value or 0)

    @property
    def cl_queue(self) -> "pyopencl.CommandQueue":
        """The device's queue as a ``pyopencl.CommandQueue`` (the caller's, for :meth:`from_queue`)."""
        if self._cl_queue is None:
            import pyopencl as cl

            self._cl_queue = cl.CommandQueue.from_int_ptr(self.cl_queue_ptr, retain=True)
        return self._cl_queue

    @property
    def cl_context(self) -> "pyopencl.Context":
        """The device's OpenCL context as a ``pyopencl.Context``."""
        return self.cl_queue.context

    def __repr__(self) -> str:
        if self.closed:
            return "<pprt.Device (closed)>"
        return f"<pprt.Device {self.name!r} on {self.platform!r}>"


_default_lock = threading.Lock()
_default: Optional[Device] = None


def default_device() -> Device:
    """The device used where none is given: created on first use with the library's defaults."""
    global _default
    with _default_lock:
        if _default is None or _default.closed:
            _default = Device()
        return _default


def _dev(device: Optional[Device]) -> Device:
    if device is None:
        return default_device()
    if not isinstance(device, Device):
        raise _bad(f"device must be a pprt.Device, got {type(device).__name__}")
    return device


# ---- array validation ----------------------------------------------------------------------------


def _float_array(name: str, a: ArrayLike, shape: Tuple[Optional[int], ...]) -> np.ndarray:
    arr = np.asarray(a)
    if arr.dtype.kind not in "fiu":
        raise _bad(f"{name} must be a real (float or integer) array, got dtype {arr.dtype}")
    _check_shape(name, arr, shape)
    return np.ascontiguousarray(arr, dtype=np.float32)


def _check_shape(name: str, arr: np.ndarray, shape: Tuple[Optional[int], ...]) -> None:
    ok = arr.ndim == len(shape) and all(want is None or got == want for got, want in zip(arr.shape, shape))
    if not ok:
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + (",)" if len(shape) == 1 else ")")
        raise _bad(f"{name} must have shape {want}, got {arr.shape}")


def _index_array(name: str, a: ArrayLike) -> np.ndarray:
    arr = np.asarray(a)
    if arr.dtype.kind not in "iu":
        raise _bad(f"{name} must be an integer array, got dtype {arr.dtype}")
    _check_shape(name, arr, (None, 3))
    if arr.size and (arr.min() < 0 or arr.max() > np.iinfo(np.uint32).max):
        bad = int(arr.min()) if arr.min() < 0 else int(arr.max())
        raise _bad(f"{name}: index {bad} is outside 0..2^32-1")
    return np.ascontiguousarray(arr, dtype=np.uint32)


def _rgb(name: str, value: ArrayLike) -> Tuple[float, float, float]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.repeat(arr, 3)
    if arr.shape != (3,):
        raise _bad(f"{name} must be a scalar or 3 values (r, g, b), got shape {arr.shape}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


# ---- scene ---------------------------------------------------------------------------------------


class Scene(_Handle):
    """A triangle mesh with per-vertex albedo, ready to bake. Create with :meth:`load` or :meth:`from_arrays`."""

    _release_fn = lib.pprtReleaseScene
    _kind = "scene"

    def __init__(self) -> None:
        raise TypeError("use pprt.Scene.load(path) or pprt.Scene.from_arrays(positions, triangles)")

    @classmethod
    def _wrap(cls, ptr: Optional[int], device: Device) -> "Scene":
        self = cls.__new__(cls)
        self._own(ptr)
        self._set_device(device)
        return self

    @classmethod
    def load(cls, path: PathLike, *, albedo: AlbedoLike = None, device: Optional[Device] = None) -> "Scene":
        """Reads a PLY, OBJ, OFF or STL mesh (vertex i of a PLY stays vertex i).

        Args:
            albedo: as in :meth:`set_albedo` (default: the library's 0.8 grey).
            device: default: :func:`default_device`.
        """
        dev = _dev(device)
        out = c_void_p()
        _check(lib.pprtNewSceneFromFile(dev._h, _path(path), byref(out)), dev._h)
        scene = cls._wrap(out.value, dev)
        if albedo is not None:
            scene.set_albedo(albedo)
        return scene

    @classmethod
    def from_arrays(
        cls,
        positions: ArrayLike,
        triangles: ArrayLike,
        normals: Optional[ArrayLike] = None,
        albedo: AlbedoLike = None,
        *,
        device: Optional[Device] = None,
    ) -> "Scene":
        """A scene from numpy arrays (copied).

        Args:
            positions: (V, 3) real array (converted to float32).
            triangles: (T, 3) integer array of vertex indices.
            normals: None (area-weighted face normals) or (V, 3) real array.
            albedo: as in :meth:`set_albedo` (default: the library's 0.8 grey).
            device: default: :func:`default_device`.

        Raises:
            Error: INVALID_ARGUMENT for a wrong shape or dtype here, and with the library's message
                for non-finite coordinates, indices out of range, only degenerate triangles, ...
        """
        dev = _dev(device)
        pos = _float_array("positions", positions, (None, 3))
        tri = _index_array("triangles", triangles)
        nrm = None if normals is None else _float_array("normals", normals, (pos.shape[0], 3))
        out = c_void_p()
        _check(
            lib.pprtNewSceneFromArrays(
                dev._h,
                _floats(pos),
                pos.shape[0],
                tri.ctypes.data_as(POINTER(c_uint32)),
                tri.shape[0],
                None if nrm is None else _floats(nrm),
                byref(out),
            ),
            dev._h,
        )
        scene = cls._wrap(out.value, dev)
        if albedo is not None:
            scene.set_albedo(albedo)
        return scene

    def set_albedo(self, albedo: Union[float, Sequence[float], np.ndarray]) -> None:
        """Sets the albedo: a grey scalar, one (r, g, b) for every vertex, or a (V, 3) array; in [0, 1]."""
        arr = np.asarray(albedo)
        if arr.dtype.kind not in "fiu":
            raise _bad(f"albedo must be real, got dtype {arr.dtype}")
        if arr.ndim == 2:
            rgb = _float_array("albedo", arr, (self.vertex_count, 3))
            _check(lib.pprtSetSceneVertexAlbedo(self._h, _floats(rgb)), self._dp)
        else:
            r, g, b = _rgb("albedo", arr)
            _check(lib.pprtSetSceneAlbedo(self._h, r, g, b), self._dp)

    def _int(self, name: str) -> int:
        v = c_int64()
        _check(lib.pprtGetSceneInt(self._h, name.encode(), byref(v)), self._dp)
        return int(v.value)

    def _floats3(self, name: str) -> np.ndarray:
        out = np.empty((self.vertex_count, 3), dtype=np.float32)
        _check(lib.pprtGetSceneFloats(self._h, name.encode(), _floats(out), out.size), self._dp)
        return out

    @property
    def vertex_count(self) -> int:
        return self._int("vertices")

    @property
    def triangle_count(self) -> int:
        """Triangles kept (degenerate ones are dropped)."""
        return self._int("triangles")

    @property
    def unreferenced_vertices(self) -> int:
        return self._int("unreferenced_vertices")

    @property
    def degenerate_triangles(self) -> int:
        return self._int("degenerate_triangles")

    @property
    def positions(self) -> np.ndarray:
        """(V, 3) float32 copy."""
        return self._floats3("positions")

    @property
    def normals(self) -> np.ndarray:
        """(V, 3) float32 copy of the normals the bake uses."""
        return self._floats3("normals")

    @property
    def albedo(self) -> np.ndarray:
        """(V, 3) float32 copy."""
        return self._floats3("albedo")

    def __repr__(self) -> str:
        if self.closed:
            return "<pprt.Scene (closed)>"
        return f"<pprt.Scene {self.vertex_count} vertices, {self.triangle_count} triangles>"


# ---- environment ---------------------------------------------------------------------------------


class Environment(_Handle):
    """Distant lighting: an environment map file or a constant sky. Create with :meth:`load` or :meth:`constant`."""

    _release_fn = lib.pprtReleaseEnvironment
    _kind = "environment"
    _options: Tuple[Optional[str], float, float]

    def __init__(self) -> None:
        raise TypeError("use pprt.Environment.load(path) or pprt.Environment.constant(rgb)")

    @classmethod
    def _make(
        cls, device: Optional[Device], spec: bytes, layout: Optional[str], rotate: float, scale: float
    ) -> "Environment":
        dev = _dev(device)
        out = c_void_p()
        _check(lib.pprtNewEnvironment(dev._h, spec, byref(out)), dev._h)
        self = cls.__new__(cls)
        self._own(out.value)
        self._set_device(dev)
        self._options = (layout, float(rotate), float(scale))
        if layout is not None:
            _check(lib.pprtSetEnvironmentString(self._h, b"layout", str(layout).encode()), dev._h)
        if rotate:
            _check(lib.pprtSetEnvironmentFloat(self._h, b"rotate", float(rotate)), dev._h)
        if scale != 1.0:
            _check(lib.pprtSetEnvironmentFloat(self._h, b"scale", float(scale)), dev._h)
        _check(lib.pprtCommitEnvironment(self._h), dev._h)
        return self

    @classmethod
    def load(
        cls,
        path: PathLike,
        *,
        layout: str = "auto",
        rotate: float = 0.0,
        scale: float = 1.0,
        device: Optional[Device] = None,
    ) -> "Environment":
        """Reads an environment map (.exr, .hdr, .pfm).

        Args:
            layout: ``auto``, ``latlong``, ``cube``, ``cross`` or ``probe``.
            rotate: degrees about +Y.
            scale: radiance factor.
        """
        return cls._make(device, _path(path), layout, rotate, scale)

    @classmethod
    def constant(
        cls, rgb: Union[float, Sequence[float]], *, scale: float = 1.0, device: Optional[Device] = None
    ) -> "Environment":
        """A sky of constant radiance ``rgb`` (a scalar or (r, g, b))."""
        r, g, b = _rgb("rgb", rgb)
        return cls._make(device, f"constant:{r!r},{g!r},{b!r}".encode(), None, 0.0, scale)

    def rotated(self, degrees: float) -> "Environment":
        """A new environment: this one's source, layout and scale, rotated ``degrees`` about +Y."""
        layout, _, scale = self._options
        return type(self)._make(self.device, _path(self.path), layout, degrees, scale)

    def _string(self, name: str) -> str:
        value = c_char_p()
        _check(lib.pprtGetEnvironmentString(self._h, name.encode(), byref(value)), self._dp)
        return (value.value or b"").decode("utf-8", "replace")

    @property
    def layout(self) -> str:
        """The layout used (``auto`` resolved)."""
        return self._string("layout")

    @property
    def path(self) -> str:
        """The source: a file name or ``constant:R,G,B``."""
        return self._string("path")

    @property
    def rotate(self) -> float:
        return self._options[1]

    def project(self, level: int) -> np.ndarray:
        """Mean radiance over each direction cell of ``level``: a (6*4**level, 3) float32 array."""
        cells = 6 * 4 ** int(level) if 0 <= int(level) <= 15 else 0
        out = np.empty((cells, 3), dtype=np.float32)
        _check(lib.pprtProjectEnvironment(self._h, int(level), _floats(out), out.size), self._dp)
        return out

    def __repr__(self) -> str:
        if self.closed:
            return "<pprt.Environment (closed)>"
        return f"<pprt.Environment {self.path!r} layout={self.layout!r} rotate={self.rotate}>"


# ---- transport -----------------------------------------------------------------------------------


class Transport(_Handle):
    """A baked transport on the device: float32 ``[channel][vertex][cell]`` plus the geometry.

    Returned by :func:`bake` and :meth:`load`; ``report`` holds the bake's JSON report as a dict
    (``None`` for a loaded transport or a progressive level).
    """

    _release_fn = lib.pprtReleaseTransport
    _kind = "transport"
    report: Optional[dict]

    def __init__(self) -> None:
        raise TypeError("use pprt.bake(scene) or pprt.Transport.load(path)")

    @classmethod
    def _wrap(cls, ptr: Optional[int], device: Device) -> "Transport":
        self = cls.__new__(cls)
        self._own(ptr)
        self._set_device(device)
        self.report = None
        return self

    @classmethod
    def load(cls, path: PathLike, *, device: Optional[Device] = None) -> "Transport":
        """Reads a ``.pprt`` file onto ``device``."""
        dev = _dev(device)
        out = c_void_p()
        _check(lib.pprtLoadTransport(dev._h, _path(path), byref(out)), dev._h)
        return cls._wrap(out.value, dev)

    def save(self, path: PathLike) -> None:
        """Writes a ``.pprt`` file (atomically), geometry included."""
        _check(lib.pprtSaveTransport(self._h, _path(path)), self._dp)

    def _int(self, name: str) -> int:
        v = c_int64()
        _check(lib.pprtGetTransportInt(self._h, name.encode(), byref(v)), self._dp)
        return int(v.value)

    @property
    def vertex_count(self) -> int:
        return self._int("vertices")

    @property
    def cell_count(self) -> int:
        """Direction cells: 6 * 4**level."""
        return self._int("cells")

    @property
    def level(self) -> int:
        return self._int("level")

    @property
    def channels(self) -> int:
        """1 (grey albedo) or 3 (RGB)."""
        return self._int("channels")

    @property
    def bounces(self) -> int:
        """Interreflection bounces run."""
        return self._int("bounces")

    @property
    def triangle_count(self) -> int:
        return self._int("triangles")

    @property
    def shape(self) -> Tuple[int, int, int]:
        """(channels, vertices, cells)."""
        return (self.channels, self.vertex_count, self.cell_count)

    @property
    def nbytes(self) -> int:
        c, v, n = self.shape
        return 4 * c * v * n

    def to_numpy(self) -> np.ndarray:
        """A host copy: float32 array of shape (channels, vertices, cells)."""
        out = np.empty(self.shape, dtype=np.float32)
        _check(lib.pprtReadTransport(self._h, _floats(out), out.size), self._dp)
        return out

    def _floats3(self, name: str) -> np.ndarray:
        out = np.empty((self.vertex_count, 3), dtype=np.float32)
        _check(lib.pprtGetTransportFloats(self._h, name.encode(), _floats(out), out.size), self._dp)
        return out

    @property
    def positions(self) -> np.ndarray:
        """(V, 3) float32 copy."""
        return self._floats3("positions")

    @property
    def normals(self) -> np.ndarray:
        """(V, 3) float32 copy."""
        return self._floats3("normals")

    @property
    def triangles(self) -> np.ndarray:
        """(T, 3) uint32 copy."""
        out = np.empty((self.triangle_count, 3), dtype=np.uint32)
        _check(
            lib.pprtGetTransportTriangles(self._h, out.ctypes.data_as(POINTER(c_uint32)), out.size), self._dp
        )
        return out

    # -- relighting --

    def relight(
        self,
        light: Union[Environment, np.ndarray, "pyopencl.array.Array"],
        *,
        queue: Optional["pyopencl.CommandQueue"] = None,
        out: Union[None, np.ndarray, "pyopencl.array.Array"] = None,
    ) -> Union[np.ndarray, "pyopencl.array.Array"]:
        """Outgoing radiance per vertex: ``rgb[v, c] = sum_j T[c'][v][j] * L[j][c]``.

        Args:
            light: an :class:`Environment` (projected by the library), a host (cells, 3) array of
                cell radiance, or a ``pyopencl.array.Array`` of 3*cells float32 (its ``offset`` is
                honoured) on the device's context.
            queue: for device arrays: the queue to enqueue on; it must be this transport's device
                queue (see :meth:`Device.from_queue`), else the library refuses it. Default: the
                queue of ``out`` or ``light``.
            out: for host lights, an optional (V, 3) float32 numpy array to fill; for device
                lights, an optional ``pyopencl.array.Array`` of 3*V float32 (offset honoured).

        Returns:
            A (V, 3) float32 numpy array for host lights; for device lights ``out`` (or a new
            (V, 3) ``pyopencl.array.Array``), filled by work enqueued on the queue (not waited for).
        """
        if isinstance(light, Environment):
            return self._relight_env(light, out)
        cla = _pyopencl_array_module(required=False)
        if cla is not None and isinstance(light, cla.Array):
            return self._relight_cl(light, queue, out)
        return self._relight_host_array(light, out)

    def _host_out(self, out: Optional[np.ndarray]) -> np.ndarray:
        v = self.vertex_count
        if out is None:
            return np.empty((v, 3), dtype=np.float32)
        if not isinstance(out, np.ndarray) or out.dtype != np.float32 or not out.flags.c_contiguous or out.size != 3 * v:
            raise _bad(f"out must be a C-contiguous float32 numpy array of 3 * {v} floats")
        if not out.flags.writeable:
            raise _bad("out is read-only")
        return out

    def _relight_env(self, env: Environment, out: Any) -> np.ndarray:
        rgb = self._host_out(out)
        _check(lib.pprtRelight(self._h, env._h, _floats(rgb), rgb.size), self._dp)
        return rgb

    def _relight_host_array(self, light: ArrayLike, out: Any) -> np.ndarray:
        cells = self.cell_count
        arr = _float_array("light", light, (cells, 3)) if np.ndim(light) == 2 else _float_array("light", light, (3 * cells,))
        rgb = self._host_out(out)
        _check(lib.pprtRelightArray(self._h, _floats(arr), arr.size, _floats(rgb), rgb.size), self._dp)
        return rgb

    def _relight_cl(self, light: Any, queue: Any, out: Any) -> Any:
        import pyopencl as cl
        import pyopencl.array as cla

        v, cells = self.vertex_count, self.cell_count
        _check_cl_array("light", light, 3 * cells)
        if out is not None:
            if not isinstance(out, cla.Array):
                raise _bad(f"out must be a pyopencl.array.Array for a device light, got {type(out).__name__}")
            _check_cl_array("out", out, 3 * v)
        q = queue
        if q is None:
            q = (out.queue if out is not None else None) or light.queue or self.device.cl_queue
        if out is None:
            out = cla.empty(q, (v, 3), np.float32)
        for a in (light, out):  # work pending on another queue must be finished before ours reads it
            if a.events and a.queue is not None and a.queue.int_ptr != q.int_ptr:
                a.finish()
        _check(
            lib.pprtRelightCL(
                self._h,
                _mem_ptr("light", light),
                int(light.offset),
                _mem_ptr("out", out),
                int(out.offset),
                int(q.int_ptr),
            ),
            self._dp,
        )
        out.add_event(cl.enqueue_marker(q))
        return out

    # -- device buffer --

    @property
    def cl_buffer_ptr(self) -> int:
        """The address of the transport's ``cl_mem`` (not retained: valid while this transport lives)."""
        mem = c_void_p()
        _check(lib.pprtGetTransportCLBuffer(self._h, byref(mem)), self._dp)
        return int(mem.value or 0)

    def as_cl_buffer(self) -> "pyopencl.Buffer":
        """The transport's device buffer as a ``pyopencl.Buffer``, without a copy.

        The Buffer retains the ``cl_mem`` and holds a reference to this transport, so it stays valid
        however long it is kept. Layout: float32 ``[channel][vertex][cell]``, read-only by contract.
        """
        import pyopencl as cl

        buf: Any = cl.Buffer.from_int_ptr(self.cl_buffer_ptr, retain=True)
        setattr(buf, "_pprt_transport", self)  # keeps the transport (and its device) alive with the Buffer
        return buf

    def as_cl_array(self, queue: Optional["pyopencl.CommandQueue"] = None) -> "pyopencl.array.Array":
        """The transport as a (channels, vertices, cells) float32 ``pyopencl.array.Array``, without a copy."""
        import pyopencl.array as cla

        arr = cla.Array(queue or self.device.cl_queue, self.shape, np.float32, data=self.as_cl_buffer())
        setattr(arr, "_pprt_transport", self)
        return arr

    def save_radiance_ply(self, rgb: ArrayLike, path: PathLike) -> None:
        """Writes the geometry with per-vertex radiance ``rgb`` ((V, 3)) as a PLY (atomically)."""
        arr = _float_array("rgb", rgb, (self.vertex_count, 3))
        _check(lib.pprtSaveRadiancePLY(self._h, _floats(arr), arr.size, _path(path)), self._dp)

    def __repr__(self) -> str:
        if self.closed:
            return "<pprt.Transport (closed)>"
        c, v, n = self.shape
        return f"<pprt.Transport level {self.level}: {c} channel(s) x {v} vertices x {n} cells>"


def _pyopencl_array_module(required: bool, why: str = ""):
    try:
        import pyopencl.array as cla
    except ImportError as e:
        if required:
            raise ImportError(f"pprt: {why} needs pyopencl (pip install pyopencl)") from e
        return None
    return cla


def _check_cl_array(name: str, a: Any, count: int) -> None:
    if a.dtype != np.float32:
        raise _bad(f"{name} must be float32, got {a.dtype}")
    if a.size != count:
        raise _bad(f"{name} must hold {count} floats, got {a.size} (shape {a.shape})")
    if not a.flags.c_contiguous:
        raise _bad(f"{name} must be C-contiguous")


def _mem_ptr(name: str, a: Any) -> int:
    ptr = getattr(a.base_data, "int_ptr", None)
    if not ptr:
        raise _bad(f"{name} must be backed by an OpenCL buffer (cl_mem), not {type(a.base_data).__name__}")
    return int(ptr)


# ---- bake ----------------------------------------------------------------------------------------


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
_FLOAT_OPTIONS = {"threshold", "max_memory"}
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
            ``max_memory`` (bytes) and ``back_faces``: which side of a hit surface reflects,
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
