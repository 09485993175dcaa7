"""Scenes: meshes from files or numpy arrays, and their albedo."""

from __future__ import annotations

from ctypes import POINTER, byref, c_int64, c_uint32, c_void_p
from typing import Optional, Sequence, Union

import numpy as np

from ._arrays import _float_array, _index_array, _rgb
from ._device import Device, _dev
from ._errors import _bad, _check
from ._handle import AlbedoLike, ArrayLike, PathLike, _floats, _Handle, _path
from ._lib import lib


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
