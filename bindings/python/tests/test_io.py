"""Meshes, environment maps and .pprt files."""

import numpy as np
import pytest

import pprt
from conftest import data_file


def test_transport_save_load_round_trip(small_transport, tmp_path, device):
    path = tmp_path / "bunny.pprt"
    small_transport.save(path)
    loaded = pprt.Transport.load(path, device=device)
    assert loaded.shape == small_transport.shape
    assert (loaded.level, loaded.bounces, loaded.triangle_count) == (
        small_transport.level,
        small_transport.bounces,
        small_transport.triangle_count,
    )
    np.testing.assert_array_equal(loaded.to_numpy(), small_transport.to_numpy())
    np.testing.assert_array_equal(loaded.positions, small_transport.positions)
    np.testing.assert_array_equal(loaded.normals, small_transport.normals)
    np.testing.assert_array_equal(loaded.triangles, small_transport.triangles)
    env = pprt.Environment.load(data_file("envmaps", "grace_cross.hdr"), device=device)
    np.testing.assert_array_equal(loaded.relight(env), small_transport.relight(env))


def test_bunny_scene_and_transport_geometry(device, small_transport):
    scene = pprt.Scene.load(data_file("meshes", "bun_zipper_res4.ply"), device=device)
    assert scene.vertex_count == small_transport.vertex_count == 453
    np.testing.assert_array_equal(scene.positions, small_transport.positions)
    assert small_transport.triangles.shape == (small_transport.triangle_count, 3)
    assert small_transport.triangles.max() < 453
    assert small_transport.channels == 3  # RGB albedo
    assert small_transport.report["vertices"] == 453


@pytest.mark.parametrize("name", ["rnl_cross.hdr", "grace_cross.hdr"])
def test_probes(device, small_transport, name):
    env = pprt.Environment.load(data_file("envmaps", name), device=device)
    assert env.layout == "cross"
    assert env.path.endswith(name)
    light = env.project(2)
    assert light.shape == (96, 3) and np.all(np.isfinite(light)) and light.min() >= 0
    rgb = small_transport.relight(env)
    assert rgb.shape == (453, 3) and np.all(np.isfinite(rgb)) and rgb.max() > 0
    # a light array gives what the environment gives (the library projects the same way)
    np.testing.assert_allclose(small_transport.relight(light), rgb, rtol=1e-5, atol=1e-6)


def test_environment_options(device):
    path = data_file("envmaps", "rnl_cross.hdr")
    env = pprt.Environment.load(path, layout="cross", device=device)
    turned = env.rotated(90)
    assert turned.rotate == 90 and turned.layout == "cross"
    assert not np.allclose(env.project(1), turned.project(1))
    scaled = pprt.Environment.load(path, scale=2.0, device=device)
    np.testing.assert_allclose(scaled.project(1), 2 * env.project(1), rtol=1e-5)
    full = pprt.Environment.load(path, rotate=360.0, device=device)
    np.testing.assert_allclose(full.project(1), env.project(1), rtol=1e-4, atol=1e-6)


def test_relight_into_out_and_radiance_ply(device, small_transport, tmp_path):
    env = pprt.Environment.constant(1.0, device=device)
    out = np.zeros((453, 3), np.float32)
    assert small_transport.relight(env, out=out) is out
    assert out.max() > 0
    with pytest.raises(pprt.Error, match="out must be"):
        small_transport.relight(env, out=np.zeros((452, 3), np.float32))
    small_transport.save_radiance_ply(out, tmp_path / "lit.ply")
    assert (tmp_path / "lit.ply").stat().st_size > 0
    with pytest.raises(pprt.Error, match="not finite"):
        bad = out.copy()
        bad[7, 1] = np.inf
        small_transport.save_radiance_ply(bad, tmp_path / "bad.ply")


def test_relight_from_a_host_light_array(device, small_transport):
    """A host (cells, 3) array goes through pprtRelightArray (no pyopencl needed): the environment's
    own projection gives the same bits as relighting with the environment; bad lights are refused."""
    env = pprt.Environment.load(data_file("envmaps", "rnl_cross.hdr"), device=device)
    expected = small_transport.relight(env)
    light = env.project(small_transport.level)
    np.testing.assert_array_equal(small_transport.relight(light), expected)
    np.testing.assert_array_equal(small_transport.relight(light.reshape(-1)), expected)  # flat 3*cells
    brighter = light.copy()
    brighter[:, 0] *= 2
    got = small_transport.relight(brighter)
    np.testing.assert_allclose(got[:, 0], 2 * expected[:, 0], rtol=1e-6)
    np.testing.assert_array_equal(got[:, 1:], expected[:, 1:])
    with pytest.raises(pprt.Error, match="must have shape"):
        small_transport.relight(light[:-1])
    bad = light.copy()
    bad[9, 2] = np.nan
    with pytest.raises(pprt.Error, match="light of cell 9 \\(channel 2\\) is not finite"):
        small_transport.relight(bad)
