"""Transports: the baked T, its geometry, files, and relighting on the host or the device."""

from __future__ import annotations

from ctypes import POINTER, byref, c_double, c_int64, c_uint32, c_void_p
from typing import TYPE_CHECKING, Any, Optional, Tuple, Union

import numpy as np

from ._arrays import _float_array
from ._device import Device, _dev
from ._environment import Environment
from ._errors import _bad, _check
from ._handle import ArrayLike, PathLike, _floats, _Handle, _path
from ._lib import lib

if TYPE_CHECKING:  # pragma: no cover
    import pyopencl
    import pyopencl.array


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
        """Bytes of the dense form (channels * vertices * cells float32)."""
        c, v, n = self.shape
        return 4 * c * v * n

    @property
    def compact(self) -> bool:
        """True for a Haar-compressed transport (:meth:`compress`)."""
        return bool(self._int("compact"))

    @property
    def coefficient_count(self) -> int:
        """Values stored: the Haar coefficients kept, or every float of a dense transport."""
        return self._int("coefficients")

    @property
    def stored_bytes(self) -> int:
        """Bytes of the representation in memory (the compact arrays, or the dense floats)."""
        return self._int("bytes")

    def compress(self, *, keep: Optional[float] = None, error: Optional[float] = None) -> "Transport":
        """A compact copy: Haar coefficients kept under one threshold for the whole transport.

        ``keep``: mean coefficients kept per vertex and channel (1..cells); ``error``: the relative
        L2 error of the coefficients allowed, in (0, 1). Give exactly one.
        """
        if (keep is None) == (error is None):
            raise _bad("give exactly one of keep= and error=")
        budget, value = ("keep", keep) if keep is not None else ("error", error)
        out = c_void_p()
        _check(lib.pprtCompressTransport(self._h, budget.encode(), float(value), byref(out)), self._dp)
        return Transport._wrap(out.value, self.device)

    def to_numpy(self) -> np.ndarray:
        """A host copy: float32 array of shape (channels, vertices, cells) (compact: reconstructed)."""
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
        env = env._on(self.device)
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

    def sh(self, order: int) -> np.ndarray:
        """SH transfer per vertex: a (V, order**2, 3) float32 array, ``[vertex][i][rgb]``.

        ``t[v, i, c] = sum_j T[c'][v][j] * Ybar[i, j]`` with ``Ybar[i, j]`` the mean of ``Y_i`` over
        cell ``j`` (basis as :meth:`Environment.sh`; a grey transport gives three equal channels),
        so a shader relights with ``(t * env.sh(order)).sum(axis=1)``, which equals
        :meth:`relight` under band-limited lighting. ``order``: 2..10.
        """
        n = int(order)
        out = np.empty((self.vertex_count, max(n, 0) ** 2, 3), dtype=np.float32)
        _check(lib.pprtProjectTransportSH(self._h, n, _floats(out), out.size), self._dp)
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
