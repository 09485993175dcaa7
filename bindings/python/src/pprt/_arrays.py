"""Validation of the numpy arrays handed to the library (shapes, dtypes, finiteness)."""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from ._errors import _bad
from ._handle import ArrayLike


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
