"""Errors: the library's PPRTError codes as an enum, and the exceptions raised for them."""

from __future__ import annotations

import ctypes
import enum
from typing import TYPE_CHECKING, Optional, Tuple, Union

from ._lib import lib

if TYPE_CHECKING:  # pragma: no cover
    from ._transport import Transport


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


def take_message(device: Optional[int]) -> Optional[str]:
    """The calling thread's first pending error message on device (None: the NULL device), taken:
    the library clears it, so the next query sees only later errors."""
    raw = ctypes.c_char_p()
    lib.pprtGetDeviceError(device, ctypes.byref(raw))
    return raw.value.decode("utf-8", "replace") if raw.value else None


def _error(code: int, device: Optional[int]) -> Error:
    """The exception for a failed call; device: the handle the library filed the message under
    (a call given no valid handle files it under the NULL device, looked at next)."""
    message = take_message(device) if device else None
    if message is None:
        message = take_message(None)
    if message is None:
        message = lib.pprtGetErrorString(code).decode()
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
