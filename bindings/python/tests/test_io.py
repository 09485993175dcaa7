"""Meshes, environment maps and .pprt files."""

import numpy as np
import pytest

import pprt
from conftest import CORPUS, bumpy, data_file


def test_transport_save_load_round_trip(small_transport, sky_files, tmp_path, device):
    path = tmp_path / "bumpy.pprt"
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
    env = pprt.Environment.load(sky_files["cross2"], device=device)
    np.testing.assert_array_equal(loaded.relight(env), small_transport.relight(env))


def test_scene_and_transport_geometry(device, small_ply, small_transport):
    """The written PLY loads vertex for vertex, and the transport keeps the scene's geometry."""
    positions, triangles = bumpy(2)
    n = len(positions)  # 162 sphere + 625 ground vertices
    scene = pprt.Scene.load(small_ply, device=device)
    assert (scene.vertex_count, scene.triangle_count) == (n, len(triangles))
    assert scene.vertex_count == small_transport.vertex_count == n
    np.testing.assert_array_equal(scene.positions, positions)
    np.testing.assert_array_equal(scene.positions, small_transport.positions)
    np.testing.assert_array_equal(small_transport.triangles, triangles)
    assert small_transport.triangles.shape == (small_transport.triangle_count, 3)
    assert small_transport.triangles.max() < n
    assert small_transport.channels == 3  # RGB albedo
    assert small_transport.report["vertices"] == n


@pytest.mark.data
def test_bunny_scene_and_transport_geometry(device):
    """The public low-res bunny: 453 vertices, kept by its transport."""
    scene = pprt.Scene.load(data_file("meshes", "bun_zipper_res4.ply"), albedo=(0.8, 0.6, 0.4), device=device)
    assert scene.vertex_count == 453
    transport = pprt.bake(scene, level=1)
    assert transport.vertex_count == 453
    np.testing.assert_array_equal(scene.positions, transport.positions)
    assert transport.triangles.shape == (transport.triangle_count, 3)
    assert transport.triangles.max() < 453
    assert transport.channels == 3  # RGB albedo
    assert transport.report["vertices"] == 453


def check_probe(env, transport):
    light = env.project(2)
    assert light.shape == (96, 3) and np.all(np.isfinite(light)) and light.min() >= 0
    rgb = transport.relight(env)
    assert rgb.shape == (transport.vertex_count, 3) and np.all(np.isfinite(rgb)) and rgb.max() > 0
    # a light array gives what the environment gives (the library projects the same way)
    np.testing.assert_allclose(transport.relight(light), rgb, rtol=1e-5, atol=1e-6)


@pytest.mark.data
@pytest.mark.parametrize("name", ["rnl_cross.hdr", "grace_cross.hdr"])
def test_probes(device, small_transport, name):
    env = pprt.Environment.load(data_file("envmaps", name), device=device)
    assert env.layout == "cross"
    assert env.path.endswith(name)
    check_probe(env, small_transport)


@pytest.mark.parametrize("name, layout", [("cross", "cross"), ("cross2", "cross"), ("latlong", "latlong"), ("probe", "probe")])
def test_written_probes(device, small_transport, sky_files, name, layout):
    """Maps the test wrote: the layout follows the aspect (3:4 cross, 2:1 lat-long, 1:1 probe)."""
    env = pprt.Environment.load(sky_files[name], device=device)
    assert env.layout == layout
    assert env.path.endswith(sky_files[name].name)
    check_probe(env, small_transport)


@pytest.mark.parametrize("name", ["latlong.pfm", "latlong.hdr", "latlong.exr"])
def test_corpus_probes(device, small_transport, name):
    """The small hand-written fixture maps, one per format."""
    env = pprt.Environment.load(CORPUS / name, device=device)
    assert env.layout == "latlong"
    check_probe(env, small_transport)


def test_written_maps_differ(device, sky_files):
    """The written maps are not constant and not alike: rotation and relighting tests mean something."""
    lights = {k: pprt.Environment.load(p, device=device).project(2) for k, p in sky_files.items()}
    for light in lights.values():
        assert light.std(axis=0).min() > 0.1 * light.mean(axis=0).min()
    assert not np.allclose(lights["cross"], lights["cross2"], rtol=0.05)


def test_environment_options(device, sky_files):
    path = sky_files["cross"]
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
    out = np.zeros((small_transport.vertex_count, 3), np.float32)
    assert small_transport.relight(env, out=out) is out
    assert out.max() > 0
    with pytest.raises(pprt.Error, match="out must be"):
        small_transport.relight(env, out=np.zeros((small_transport.vertex_count - 1, 3), np.float32))
    small_transport.save_radiance_ply(out, tmp_path / "lit.ply")
    assert (tmp_path / "lit.ply").stat().st_size > 0
    with pytest.raises(pprt.Error, match="not finite"):
        bad = out.copy()
        bad[7, 1] = np.inf
        small_transport.save_radiance_ply(bad, tmp_path / "bad.ply")


def test_relight_from_a_host_light_array(device, small_transport, sky_files):
    """A host (cells, 3) array goes through pprtRelightArray (no pyopencl needed): the environment's
    own projection gives the same bits as relighting with the environment; bad lights are refused."""
    env = pprt.Environment.load(sky_files["cross"], device=device)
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
