"""pprt: parallel progressive precomputed radiance transfer, from Python.

A thin ctypes layer over libpprt's C API (include/pprt/pprt.h): numpy arrays in and out, and
pyopencl interop (share a ``pyopencl.CommandQueue``, get the transport as a ``pyopencl.Buffer``,
relight ``pyopencl.array.Array`` lights on the device).

Quick start::

    import pprt
    scene = pprt.Scene.load("bun_zipper.ply", albedo=0.8)
    transport = pprt.bake(scene, level=3)
    rgb = transport.relight(pprt.Environment.load("rnl_cross.hdr"))   # (V, 3) float32
"""

from ._bake import BakeProgress, LevelInfo, bake
from ._device import Device, default_device
from ._environment import Environment
from ._errors import Cancelled, Error, ErrorCode, library_version
from ._scene import Scene
from ._transport import Transport
from ._lib import library_path
from ._view import default_scene, view

from ._version import __version__

__all__ = [
    "BakeProgress",
    "Cancelled",
    "Device",
    "Environment",
    "Error",
    "ErrorCode",
    "LevelInfo",
    "Scene",
    "Transport",
    "bake",
    "default_device",
    "default_scene",
    "library_path",
    "library_version",
    "view",
    "__version__",
]
