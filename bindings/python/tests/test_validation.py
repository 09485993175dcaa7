"""from_arrays validation (shapes, dtypes, NaN, index range) and the Error type."""

import numpy as np
import pytest

import pprt
from conftest import CORPUS, octahedron


def expect_error(code, fn, *args, match=None, **kwargs):
    with pytest.raises(pprt.Error, match=match) as info:
        fn(*args, **kwargs)
    assert info.value.code == code
    return info.value


@pytest.mark.parametrize(
    "positions, triangles, what",
    [
        (np.zeros((6, 2)), None, "positions must have shape"),
        (np.zeros(18), None, "positions must have shape"),
        (None, np.zeros((8, 4), np.uint32), "triangles must have shape"),
        (None, np.zeros((8, 3), np.float32), "triangles must be an integer array"),
        (np.zeros((6, 3), np.complex64), None, "positions must be a real"),
        (np.array([["a"] * 3] * 6), None, "positions must be a real"),
        (None, -np.ones((8, 3), np.int64), "index -1"),
    ],
)
def test_shapes_and_dtypes(device, positions, triangles, what):
    p, t = octahedron()
    p = p if positions is None else positions
    t = t if triangles is None else triangles
    expect_error(pprt.ErrorCode.INVALID_ARGUMENT, pprt.Scene.from_arrays, p, t, device=device, match=what)


def test_nan_position_carries_the_library_message(device):
    p, t = octahedron()
    p[3, 1] = np.nan
    e = expect_error(pprt.ErrorCode.INVALID_ARGUMENT, pprt.Scene.from_arrays, p, t, device=device)
    assert "vertex 3" in e.message and "non-finite" in e.message
    assert e.name == "PPRT_ERROR_INVALID_ARGUMENT"
    assert str(e) == f"PPRT_ERROR_INVALID_ARGUMENT: {e.message}"


def test_index_out_of_range(device):
    p, t = octahedron()
    t[5, 2] = 6
    e = expect_error(pprt.ErrorCode.INVALID_ARGUMENT, pprt.Scene.from_arrays, p, t, device=device)
    assert "triangle 5" in e.message and "out of range" in e.message


def test_empty_and_degenerate(device):
    p, t = octahedron()
    expect_error(pprt.ErrorCode.INVALID_ARGUMENT, pprt.Scene.from_arrays, p, t[:0], device=device, match="no triangles")
    expect_error(
        pprt.ErrorCode.INVALID_ARGUMENT,
        pprt.Scene.from_arrays,
        p,
        np.array([[0, 0, 1]]),
        device=device,
        match="degenerate",
    )


def test_albedo(device):
    p, t = octahedron()
    expect_error(pprt.ErrorCode.INVALID_ARGUMENT, pprt.Scene.from_arrays, p, t, albedo=1.5, device=device, match=r"\[0, 1\]")
    expect_error(pprt.ErrorCode.INVALID_ARGUMENT, pprt.Scene.from_arrays, p, t, albedo=(1, 2), device=device)
    expect_error(pprt.ErrorCode.INVALID_ARGUMENT, pprt.Scene.from_arrays, p, t, albedo=np.zeros((5, 3)), device=device)
    s = pprt.Scene.from_arrays(p, t, albedo=np.full((6, 3), 0.25), device=device)
    np.testing.assert_array_equal(s.albedo, 0.25)
    s.set_albedo((0.1, 0.2, 0.3))
    np.testing.assert_allclose(s.albedo, np.tile([0.1, 0.2, 0.3], (6, 1)))


def test_dtypes_are_converted(device):
    p, t = octahedron()
    s = pprt.Scene.from_arrays(p.astype(np.float64).tolist(), t.astype(np.int16), device=device)
    assert (s.vertex_count, s.triangle_count) == (6, 8)
    np.testing.assert_array_equal(s.positions, p)


def test_io_errors(device, tmp_path):
    e = expect_error(pprt.ErrorCode.IO, pprt.Scene.load, tmp_path / "missing.ply", device=device)
    assert "missing.ply" in e.message
    expect_error(pprt.ErrorCode.IO, pprt.Scene.load, tmp_path / "mesh.xyz", device=device, match="extension")
    (tmp_path / "bad.pprt").write_bytes(b"not a transport")
    expect_error(pprt.ErrorCode.IO, pprt.Transport.load, tmp_path / "bad.pprt", device=device)
    with pytest.raises(pprt.Error) as info:
        pprt.Environment.load(tmp_path / "missing.hdr", device=device)
    assert info.value.code == pprt.ErrorCode.IO and "missing.hdr" in info.value.message


def test_option_errors(device):
    p, t = octahedron()
    scene = pprt.Scene.from_arrays(p, t, device=device)
    expect_error(pprt.ErrorCode.INVALID_ARGUMENT, pprt.bake, scene, level=99, match="level must be in")
    expect_error(pprt.ErrorCode.INVALID_ARGUMENT, pprt.bake, scene, threshold=-1.0)
    expect_error(pprt.ErrorCode.INVALID_ARGUMENT, pprt.bake, scene, level=1, overlap=2, match="0 or 1")
    with pytest.raises(TypeError, match="unknown option"):
        pprt.bake(scene, levels=2)
    with pytest.raises(TypeError):
        pprt.Device(colour="blue")  # the options are keywords; the old config string is gone
    with pytest.raises(TypeError):
        pprt.Device("threads=2")
    expect_error(pprt.ErrorCode.UNSUPPORTED_DEVICE, pprt.Device, device="no-such-device-xyz",
                 match="no OpenCL device matches 'no-such-device-xyz'")
    path = CORPUS / "latlong.hdr"
    expect_error(pprt.ErrorCode.INVALID_ARGUMENT, pprt.Environment.load, path, layout="sideways", device=device)


def test_error_is_an_exception_with_code():
    e = pprt.Error(pprt.ErrorCode.IO, "disk on fire")
    assert isinstance(e, RuntimeError)
    assert (e.code, e.name, e.message) == (pprt.ErrorCode.IO, "PPRT_ERROR_IO", "disk on fire")
    assert issubclass(pprt.Cancelled, pprt.Error)


def test_device_options_are_validated_at_commit(tmp_path):
    """Device(...) keywords go through the typed setters, then pprtCommitDevice validates them."""
    expect_error(pprt.ErrorCode.INVALID_ARGUMENT, pprt.Device, threads=-1, match="'threads' must be in 0..1024")
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    expect_error(pprt.ErrorCode.IO, pprt.Device, cache=str(blocker / "cache"), match="cannot create the folder")
    dev = pprt.Device(threads=1, verbose=False, cache="off")
    assert dev.name


def test_error_messages_are_the_failing_calls(device):
    """A message is taken with its error: a later failure reports its own, not an earlier one's."""
    p, t = octahedron()
    scene = pprt.Scene.from_arrays(p, t, device=device)
    expect_error(pprt.ErrorCode.INVALID_ARGUMENT, pprt.bake, scene, level=99, match="level must be in")
    expect_error(pprt.ErrorCode.IO, pprt.Scene.load, "/nonexistent/mesh.ply", device=device, match="/nonexistent/mesh.ply")


def test_error_messages_are_per_thread(device):
    """Two threads failing on one device at once each get their own call's message."""
    import threading

    seen = {}

    def fail(i):
        for r in range(20):
            path = f"/nonexistent/thread{i}-{r}.ply"
            try:
                pprt.Scene.load(path, device=device)
            except pprt.Error as e:
                if path not in e.message:
                    seen[i] = e.message
                    return

    threads = [threading.Thread(target=fail, args=(i,)) for i in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert seen == {}
