"""Distant environments: maps from files, constants and the embedded sky."""

from __future__ import annotations

from ctypes import byref, c_char_p, c_void_p
from typing import Dict, Optional, Sequence, Tuple, Union

import numpy as np

from ._arrays import _rgb
from ._device import Device, _dev
from ._errors import _check
from ._handle import PathLike, _floats, _Handle, _path
from ._lib import lib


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
        self._spec = spec
        self._copies: Dict[int, "Environment"] = {}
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

    def _on(self, device: Device) -> "Environment":
        """This environment on ``device``: itself, or a copy read there once and kept.

        An environment is data until it is used: the library ties each handle to one device, so a
        transport on another device (e.g. one made with ``Device.from_queue``) gets its own copy.
        """
        if device._h == self._dp:
            return self
        copy = self._copies.get(device._h)
        if copy is None or copy.closed:
            layout, rotate, scale = self._options
            copy = self._copies[device._h] = type(self)._make(device, self._spec, layout, rotate, scale)
        return copy

    def _string(self, name: str) -> str:
        value = c_char_p()
        _check(lib.pprtGetEnvironmentString(self._h, name.encode(), byref(value)), self._dp)
        return (value.value or b"").decode("utf-8", "replace")

    @property
    def layout(self) -> str:
        """The layout used (``auto`` resolved)."""
        return self._string("layout_used")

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

    def sh(self, order: int) -> np.ndarray:
        """SH coefficients of the map: an (order**2, 3) float32 array, ``[i][rgb]``.

        ``l[i, c]`` is the integral of the map's radiance times ``Y_i`` over the sphere: real,
        orthonormal SH (Ramamoorthi & Hanrahan's normalisation), index ``i = l*l + l + m``, in pprt's
        world frame (x, y, z) = (+X, +Y, +Z). ``order``: 2..10. See :meth:`Transport.sh`.
        """
        n = int(order)
        out = np.empty((max(n, 0) ** 2, 3), dtype=np.float32)
        _check(lib.pprtProjectEnvironmentSH(self._h, n, _floats(out), out.size), self._dp)
        return out

    def __repr__(self) -> str:
        if self.closed:
            return "<pprt.Environment (closed)>"
        return f"<pprt.Environment {self.path!r} layout={self.layout!r} rotate={self.rotate}>"
