"""The OpenCL device: creation (own queue or a pyopencl one) and its properties."""

from __future__ import annotations

import threading
from ctypes import byref, c_char_p, c_void_p
from typing import TYPE_CHECKING, Any, Optional, Union

from ._errors import _bad, _check
from ._handle import _Handle
from ._lib import lib

if TYPE_CHECKING:  # pragma: no cover
    import pyopencl
    import pyopencl.array


class Device(_Handle):
    """An OpenCL device with its queue, Embree and compiled kernels.

    The keyword options are the library's device options, set with its typed setters before
    ``pprtCommitDevice`` (which validates them and says what is wrong); unset ones keep their
    defaults.

    Args:
        device: an index or a substring of the OpenCL device name (default: ``$PPRT_DEVICE``,
            else the first PoCL CPU device).
        threads: Embree ray-tracing threads (0: all cores).
        verbose: log to stderr.
        cache: the folder of built OpenCL program binaries, ``"off"`` for none (default
            ``$PPRT_CACHE_DIR``, else ``$XDG_CACHE_HOME/pprt``, else ``~/.cache/pprt``).
    """

    _release_fn = lib.pprtReleaseDevice
    _kind = "device"

    def __init__(
        self,
        *,
        device: Union[str, int, None] = None,
        threads: Optional[int] = None,
        verbose: Optional[bool] = None,
        cache: Optional[str] = None,
    ):
        out = c_void_p()
        _check(lib.pprtNewDevice(byref(out)))
        self._own(out.value)
        self._cl_queue: Any = None
        self._configure(device=device, threads=threads, verbose=verbose, cache=cache)

    def _configure(self, **options: Any) -> None:
        """Sets the options that are not None, then commits the device."""
        for name, value in options.items():
            if value is None:
                continue
            key = name.encode()
            if isinstance(value, bool):
                _check(lib.pprtSetDeviceBool(self._h, key, int(value)), self._h)
            elif isinstance(value, int) and name != "device":
                _check(lib.pprtSetDeviceInt(self._h, key, value), self._h)
            else:
                _check(lib.pprtSetDeviceString(self._h, key, str(value).encode()), self._h)
        _check(lib.pprtCommitDevice(self._h), self._h)

    @classmethod
    def from_queue(
        cls,
        queue: "pyopencl.CommandQueue",
        *,
        threads: Optional[int] = None,
        verbose: Optional[bool] = None,
        cache: Optional[str] = None,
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
        _check(lib.pprtNewDeviceFromCLQueue(ptr, byref(out)))
        self._own(out.value)
        self._cl_queue = None if isinstance(queue, int) else queue
        self._configure(threads=threads, verbose=verbose, cache=cache)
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
