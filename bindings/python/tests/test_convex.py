"""The analytic convex case: no occlusion, no interreflection, so under a constant sky L every
vertex reflects exactly albedo * L (the cosine-weighted hemisphere integral of a Lambertian BRDF)."""

import numpy as np
import pytest

import pprt
from conftest import icosphere, octahedron


@pytest.mark.parametrize("level", [0, 2, 3])
def test_octahedron_grey_constant_sky(device, level):
    p, t = octahedron()
    scene = pprt.Scene.from_arrays(p, t, albedo=0.5, device=device)
    transport = pprt.bake(scene, level=level)
    assert transport.level == level
    assert transport.cell_count == 6 * 4**level
    assert transport.channels == 1
    rgb = transport.relight(pprt.Environment.constant((1, 2, 3), device=device))
    assert rgb.shape == (6, 3) and rgb.dtype == np.float32
    np.testing.assert_allclose(rgb, np.tile([0.5, 1.0, 1.5], (6, 1)), atol=1e-5)


def test_icosphere_rgb_albedo_constant_sky(device):
    p, t = icosphere(2)
    albedo = np.random.default_rng(1).uniform(0.1, 0.9, size=(len(p), 3))
    scene = pprt.Scene.from_arrays(p, t, albedo=albedo, device=device)
    # the computed (area-weighted) normals point outwards: the mesh is wound counter-clockwise
    assert np.all(np.sum(scene.normals * p, axis=1) > 0.9)
    np.testing.assert_allclose(scene.albedo, albedo, atol=1e-6)
    transport = pprt.bake(scene, level=3)
    assert transport.channels == 3
    assert transport.shape == (3, len(p), 384)
    sky = np.array([0.25, 1.0, 4.0])
    rgb = transport.relight(pprt.Environment.constant(sky, device=device))
    np.testing.assert_allclose(rgb, albedo * sky, atol=1e-5)


def test_icosphere_projected_light_and_transport_sums(device):
    p, t = icosphere(1)
    scene = pprt.Scene.from_arrays(p, t, normals=p, albedo=0.7, device=device)
    transport = pprt.bake(scene, level=2)
    env = pprt.Environment.constant(2.0, device=device)
    light = env.project(2)
    assert light.shape == (96, 3)
    np.testing.assert_allclose(light, 2.0, rtol=1e-6)
    # each vertex's transport row integrates the albedo over its (unoccluded) hemisphere
    T = transport.to_numpy()
    assert T.shape == (1, len(p), 96)
    np.testing.assert_allclose(T.sum(axis=2), 0.7, atol=1e-5)
    np.testing.assert_allclose(transport.relight(env), 1.4, atol=1e-5)
