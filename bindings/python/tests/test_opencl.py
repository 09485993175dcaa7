"""pyopencl interop, both directions: a pyopencl queue into pprt, pprt's buffers and queue out."""

import gc

import numpy as np
import pytest

import pprt
from conftest import bumpy

cl = pytest.importorskip("pyopencl")
cla = pytest.importorskip("pyopencl.array")


@pytest.fixture(scope="module")
def shared(cl_device):
    """A transport (bumpy(2) on its ground plane) baked on the device that shares the test's pyopencl queue."""
    scene = pprt.Scene.from_arrays(*bumpy(2), albedo=(0.9, 0.5, 0.3), device=cl_device)
    return pprt.bake(scene, level=2)


def test_device_from_queue_shares_it(cl_queue, cl_device):
    assert cl_device.cl_queue is cl_queue
    assert cl_device.cl_queue_ptr == cl_queue.int_ptr
    assert cl_device.cl_context == cl_queue.context
    assert cl_device.name == cl_queue.device.name.strip()
    assert "Portable Computing Language" in cl_device.platform or cl_device.platform


def test_from_queue_rejects_non_queues():
    with pytest.raises(pprt.Error):
        pprt.Device.from_queue(object())


def test_environment_of_the_default_device_relights_a_shared_queue_transport(shared, cl_device):
    """An environment is data until it is used: one made on the default device relights a transport
    of a Device.from_queue device, as one made on that device does (the C API would refuse the pair)."""
    env = pprt.Environment.constant((0.7, 0.8, 1.1))
    assert env.device.cl_queue_ptr != cl_device.cl_queue_ptr
    expected = shared.relight(pprt.Environment.constant((0.7, 0.8, 1.1), device=cl_device))
    np.testing.assert_array_equal(shared.relight(env), expected)
    np.testing.assert_array_equal(shared.relight(env), expected)  # the kept copy
    assert float(expected.max()) > 0


def test_as_cl_buffer_reads_back_like_to_numpy(cl_queue, shared):
    buf = shared.as_cl_buffer()
    assert isinstance(buf, cl.Buffer)
    assert buf.int_ptr == shared.cl_buffer_ptr  # the library's cl_mem itself: no copy
    assert buf.size == shared.nbytes
    host = np.empty(shared.shape, np.float32)
    cl.enqueue_copy(cl_queue, host, buf)
    np.testing.assert_array_equal(host, shared.to_numpy())
    arr = shared.as_cl_array()
    assert arr.shape == shared.shape and arr.queue is cl_queue
    np.testing.assert_array_equal(arr.get(), shared.to_numpy())


def test_buffer_outlives_the_transport(cl_queue, cl_device):
    scene = pprt.Scene.from_arrays(*bumpy(2), device=cl_device)
    t = pprt.bake(scene, level=1)
    expected = t.to_numpy()
    buf = t.as_cl_buffer()
    del t, scene
    gc.collect()
    host = np.empty_like(expected)
    cl.enqueue_copy(cl_queue, host, buf)
    np.testing.assert_array_equal(host, expected)


def test_pprt_queue_into_pyopencl(device):
    """A device pprt created itself: its queue and buffers work from pyopencl."""
    q = device.cl_queue
    assert isinstance(q, cl.CommandQueue) and q.int_ptr == device.cl_queue_ptr
    scene = pprt.Scene.from_arrays(*bumpy(2), device=device)
    t = pprt.bake(scene, level=1)
    np.testing.assert_array_equal(t.as_cl_array().get(), t.to_numpy())
    light = cla.to_device(q, pprt.Environment.constant((1, 2, 3), device=device).project(1))
    out = t.relight(light)
    np.testing.assert_allclose(out.get(), t.relight(pprt.Environment.constant((1, 2, 3), device=device)), rtol=1e-6)


def test_relight_device_arrays_with_offsets(cl_queue, cl_device, shared, sky_files):
    env = pprt.Environment.load(sky_files["cross"], device=cl_device)
    expected = shared.relight(env)
    light = env.project(shared.level)
    lights = cla.zeros(cl_queue, (3,) + light.shape, np.float32)
    lights[2].set(light)
    outs = cla.zeros(cl_queue, (3, shared.vertex_count, 3), np.float32)
    assert lights[2].offset > 0 and outs[1].offset > 0
    result = shared.relight(lights[2], queue=cl_queue, out=outs[1])
    assert result.offset == outs[1].offset and result.base_data.int_ptr == outs.base_data.int_ptr
    got = outs.get()
    np.testing.assert_allclose(got[1], expected, rtol=1e-5, atol=1e-7)
    assert not got[0].any() and not got[2].any()  # nothing written outside the slice
    # out omitted: a new (V, 3) device array on the light's queue
    fresh = shared.relight(lights[2])
    assert isinstance(fresh, cla.Array) and fresh.shape == (shared.vertex_count, 3)
    np.testing.assert_allclose(fresh.get(), expected, rtol=1e-5, atol=1e-7)


def test_relight_an_animation_on_the_device(cl_queue, cl_device, shared, sky_files):
    env = pprt.Environment.load(sky_files["cross2"], device=cl_device)
    frames = [env.rotated(a) for a in (0, 90, 180, 270)]
    lights = cla.to_device(cl_queue, np.stack([f.project(shared.level) for f in frames]))
    outs = cla.empty(cl_queue, (len(frames), shared.vertex_count, 3), np.float32)
    for i in range(len(frames)):
        shared.relight(lights[i], out=outs[i])
    got = outs.get()
    for i, f in enumerate(frames):
        np.testing.assert_allclose(got[i], shared.relight(f), rtol=1e-5, atol=1e-7)


def test_mismatched_queue_is_refused(cl_queue, cl_device, shared):
    other = cl.CommandQueue(cl_queue.context)
    light = cla.zeros(cl_queue, (shared.cell_count, 3), np.float32)
    with pytest.raises(pprt.Error) as info:
        shared.relight(light, queue=other)
    assert info.value.code == pprt.ErrorCode.INVALID_ARGUMENT
    assert "queue" in info.value.message
    with pytest.raises(pprt.Error, match="queue"):
        shared.relight(cla.zeros(other, (shared.cell_count, 3), np.float32))


def test_device_array_checks(cl_queue, shared):
    with pytest.raises(pprt.Error, match="float32"):
        shared.relight(cla.zeros(cl_queue, (shared.cell_count, 3), np.float64))
    with pytest.raises(pprt.Error, match="must hold"):
        shared.relight(cla.zeros(cl_queue, (shared.cell_count - 1, 3), np.float32))
    with pytest.raises(pprt.Error, match="must hold"):
        shared.relight(
            cla.zeros(cl_queue, (shared.cell_count, 3), np.float32),
            out=cla.zeros(cl_queue, (shared.vertex_count, 2), np.float32),
        )


def test_compact_transport_relights_pyopencl_arrays(shared, cl_queue):
    """A compact transport takes the same zero-copy device path: light and output stay on the device."""
    c = shared.compress(keep=32)
    rng = np.random.default_rng(9)
    light = rng.uniform(0.0, 2.0, (shared.cell_count, 3)).astype(np.float32)
    out = cla.zeros(cl_queue, (shared.vertex_count, 3), np.float32)
    result = c.relight(cla.to_device(cl_queue, light), queue=cl_queue, out=out)
    assert result is out
    np.testing.assert_allclose(out.get(), c.relight(light), rtol=1e-5, atol=1e-6)
