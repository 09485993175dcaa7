"""One library reference per Python object (the base of every wrapper), and small ctypes helpers."""

from __future__ import annotations

import os
import weakref
from ctypes import POINTER, c_float
from typing import TYPE_CHECKING, Any, Callable, Optional, Sequence, Union

import numpy as np

from ._errors import Error, ErrorCode

if TYPE_CHECKING:  # pragma: no cover
    from ._device import Device

ArrayLike = Any
PathLike = Union[str, "os.PathLike[str]"]
AlbedoLike = Union[None, float, Sequence[float], np.ndarray]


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
            from ._device import Device  # a device module imports this one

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
