"""ctypes declarations of the C API in include/pprt/pprt.h (nothing else lives here).

The shared library is looked up, in order, at ``$PPRT_LIBRARY`` (a path to ``libpprt.so.N``, for
development against a build tree) and next to this file (where ``pip install`` puts it).
ctypes releases the GIL around every call, so bakes and relights run without holding it.
"""

from __future__ import annotations

import ctypes
import glob
import os
from ctypes import (
    CFUNCTYPE,
    POINTER,
    Structure,
    c_char_p,
    c_double,
    c_float,
    c_int,
    c_int64,
    c_size_t,
    c_uint32,
    c_void_p,
)

__all__ = ["lib", "library_path", "LevelInfoC", "BakeProgressC", "LEVEL_CALLBACK", "PROGRESS_CALLBACK", "ERROR_CALLBACK"]


def _find_library() -> str:
    env = os.environ.get("PPRT_LIBRARY")
    if env:
        return env
    here = os.path.dirname(os.path.abspath(__file__))
    found = sorted(glob.glob(os.path.join(here, "libpprt.so*")))
    if not found:
        raise ImportError(
            f"pprt: libpprt.so not found in {here} (reinstall with `pip install ./bindings/python`, "
            "or point $PPRT_LIBRARY at a built libpprt.so.N)"
        )
    return found[0]


library_path: str = _find_library()
lib = ctypes.CDLL(library_path)

_p = c_void_p  # every handle is an opaque pointer
_err = c_int  # PPRTError


class LevelInfoC(Structure):
    """PPRTLevelInfo."""

    _fields_ = [
        ("level", c_int),
        ("cells", c_int),
        ("bounces", c_int),
        ("raysTraced", c_int64),
        ("raysReused", c_int64),
        ("publishedMs", c_double),
        ("traceMs", c_double),
        ("dsMs", c_double),
        ("irMs", c_double),
    ]


class BakeProgressC(Structure):
    """PPRTBakeProgress."""

    _fields_ = [("raysTraced", c_int64), ("bounce", c_int), ("bounceCap", c_int)]


LEVEL_CALLBACK = CFUNCTYPE(c_int, c_void_p, c_void_p, POINTER(LevelInfoC))
PROGRESS_CALLBACK = CFUNCTYPE(c_int, c_void_p, c_int, c_char_p, c_double, c_double)
ERROR_CALLBACK = CFUNCTYPE(None, c_void_p, c_int, c_char_p)

_P = POINTER
_signatures = {
    "pprtGetVersion": (c_uint32, []),
    "pprtGetErrorString": (c_char_p, [c_int]),
    "pprtGetDeviceError": (_err, [_p, _P(c_char_p)]),
    "pprtSetDeviceErrorCallback": (_err, [_p, ERROR_CALLBACK, c_void_p]),
    # device
    "pprtNewDevice": (_err, [_P(_p)]),
    "pprtNewDeviceFromCLQueue": (_err, [_p, _P(_p)]),
    "pprtSetDeviceInt": (_err, [_p, c_char_p, c_int64]),
    "pprtSetDeviceBool": (_err, [_p, c_char_p, c_int]),
    "pprtSetDeviceString": (_err, [_p, c_char_p, c_char_p]),
    "pprtGetDeviceInt": (_err, [_p, c_char_p, _P(c_int64)]),
    "pprtGetDeviceBool": (_err, [_p, c_char_p, _P(c_int)]),
    "pprtCommitDevice": (_err, [_p]),
    "pprtRetainDevice": (_err, [_p]),
    "pprtReleaseDevice": (_err, [_p]),
    "pprtGetDeviceString": (_err, [_p, c_char_p, _P(c_char_p)]),
    "pprtGetDeviceCLQueue": (_err, [_p, _P(_p)]),
    # scene
    "pprtNewSceneFromFile": (_err, [_p, c_char_p, _P(_p)]),
    "pprtNewSceneFromArrays": (_err, [_p, _P(c_float), c_size_t, _P(c_uint32), c_size_t, _P(c_float), _P(_p)]),
    "pprtRetainScene": (_err, [_p]),
    "pprtReleaseScene": (_err, [_p]),
    "pprtSetSceneAlbedo": (_err, [_p, c_float, c_float, c_float]),
    "pprtSetSceneVertexAlbedo": (_err, [_p, _P(c_float)]),
    "pprtGetSceneInt": (_err, [_p, c_char_p, _P(c_int64)]),
    "pprtGetSceneFloats": (_err, [_p, c_char_p, _P(c_float), c_size_t]),
    # bake
    "pprtNewBake": (_err, [_p, _P(_p)]),
    "pprtRetainBake": (_err, [_p]),
    "pprtReleaseBake": (_err, [_p]),
    "pprtSetBakeInt": (_err, [_p, c_char_p, c_int64]),
    "pprtSetBakeFloat": (_err, [_p, c_char_p, c_double]),
    "pprtSetBakeString": (_err, [_p, c_char_p, c_char_p]),
    "pprtGetBakeInt": (_err, [_p, c_char_p, _P(c_int64)]),
    "pprtGetBakeFloat": (_err, [_p, c_char_p, _P(c_double)]),
    "pprtGetBakeString": (_err, [_p, c_char_p, _P(c_char_p)]),
    "pprtSetBakeLevelCallback": (_err, [_p, LEVEL_CALLBACK, c_void_p]),
    "pprtSetBakeProgressCallback": (_err, [_p, PROGRESS_CALLBACK, c_void_p]),
    "pprtCommitBake": (_err, [_p]),
    "pprtExecuteBake": (_err, [_p, _P(_p)]),
    "pprtGetBakeReport": (_err, [_p, _P(c_char_p)]),
    "pprtGetBakeProgress": (_err, [_p, _P(BakeProgressC)]),
    # transport
    "pprtRetainTransport": (_err, [_p]),
    "pprtReleaseTransport": (_err, [_p]),
    "pprtGetTransportInt": (_err, [_p, c_char_p, _P(c_int64)]),
    "pprtCompressTransport": (_err, [_p, c_char_p, c_double, _P(_p)]),
    "pprtReadTransport": (_err, [_p, _P(c_float), c_size_t]),
    "pprtGetTransportCLBuffer": (_err, [_p, _P(_p)]),
    "pprtSaveTransport": (_err, [_p, c_char_p]),
    "pprtLoadTransport": (_err, [_p, c_char_p, _P(_p)]),
    "pprtGetTransportFloats": (_err, [_p, c_char_p, _P(c_float), c_size_t]),
    "pprtGetTransportTriangles": (_err, [_p, _P(c_uint32), c_size_t]),
    # environment
    "pprtNewEnvironment": (_err, [_p, c_char_p, _P(_p)]),
    "pprtRetainEnvironment": (_err, [_p]),
    "pprtReleaseEnvironment": (_err, [_p]),
    "pprtSetEnvironmentString": (_err, [_p, c_char_p, c_char_p]),
    "pprtSetEnvironmentFloat": (_err, [_p, c_char_p, c_double]),
    "pprtGetEnvironmentFloat": (_err, [_p, c_char_p, _P(c_double)]),
    "pprtCommitEnvironment": (_err, [_p]),
    "pprtGetEnvironmentString": (_err, [_p, c_char_p, _P(c_char_p)]),
    "pprtProjectEnvironment": (_err, [_p, c_int, _P(c_float), c_size_t]),
    # relight
    "pprtRelight": (_err, [_p, _p, _P(c_float), c_size_t]),
    "pprtRelightCL": (_err, [_p, _p, c_size_t, _p, c_size_t, _p]),
    "pprtRelightArray": (_err, [_p, _P(c_float), c_size_t, _P(c_float), c_size_t]),
    "pprtSaveRadiancePLY": (_err, [_p, _P(c_float), c_size_t, c_char_p]),
    # spherical harmonics
    "pprtProjectTransportSH": (_err, [_p, c_int, _P(c_float), c_size_t]),
    "pprtProjectEnvironmentSH": (_err, [_p, c_int, _P(c_float), c_size_t]),
}

for _name, (_restype, _argtypes) in _signatures.items():
    _fn = getattr(lib, _name)
    _fn.restype = _restype
    _fn.argtypes = _argtypes
