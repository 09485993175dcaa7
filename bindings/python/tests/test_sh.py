"""SH exports: Transport.sh and Environment.sh (docs/design.md, "SH exports")."""

import numpy as np
import pytest

import pprt
from conftest import bumpy, write_pfm

C1 = np.sqrt(3 / (4 * np.pi))  # 0.488603: Y1 = C1 y, Y2 = C1 z, Y3 = C1 x (R&H 2001, world frame)
C2 = np.sqrt(15 / (4 * np.pi))  # 1.092548: Y7 = C2 x z


def latlong_directions(w: int, h: int):
    """OpenEXR's LatLongMap::direction at texel centres: (x, y, z) arrays of shape (h, w)."""
    row, col = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    lat = -np.pi * (row / (h - 1) - 0.5)
    lon = -2 * np.pi * (col / (w - 1) - 0.5)
    return np.sin(lon) * np.cos(lat), np.sin(lat), np.cos(lon) * np.cos(lat)


def band_limited_map(path, w=512, h=256):
    """A lat-long PFM of radiance with SH content in bands 0..2 only, and its coefficients (9, 3)."""
    x, y, z = latlong_directions(w, h)
    img = np.stack([1 + 0.5 * y, 1 + 0.25 * x + 0.3 * x * z, 0.8 - 0.4 * z], -1)
    s = np.sqrt(4 * np.pi)
    expected = np.zeros((9, 3))
    expected[0] = [s, s, 0.8 * s]
    expected[1, 0] = 0.5 / C1
    expected[3, 1] = 0.25 / C1
    expected[7, 1] = 0.3 / C2
    expected[2, 2] = -0.4 / C1
    return write_pfm(path, img), expected


def test_environment_sh_recovers_the_maps_coefficients(device, tmp_path):
    path, expected = band_limited_map(tmp_path / "band_limited.pfm")
    env = pprt.Environment.load(path, device=device)
    l = env.sh(4)
    assert l.shape == (16, 3) and l.dtype == np.float32
    # texels hold L at their centres: the piecewise-constant map's integral is off by the midpoint
    # rule's error per texel, ~h^2/24 * l(l+1) relative (h = 2 pi / 511), ~1e-4 of values up to 3.5
    # (measured 1e-5)
    np.testing.assert_allclose(l[:9], expected, atol=5e-4)
    np.testing.assert_allclose(l[9:], 0, atol=5e-4)
    # a lower order is a prefix
    np.testing.assert_array_equal(env.sh(2), l[:4])


def test_sh_dot_product_matches_relight_under_band_limited_light(device, tmp_path):
    path, _ = band_limited_map(tmp_path / "band_limited.pfm")
    env = pprt.Environment.load(path, device=device)
    p, t = bumpy(2)
    rgb_albedo = np.stack([np.full(len(p), 0.8), np.linspace(0.2, 0.9, len(p)), np.full(len(p), 0.5)], -1)
    scene = pprt.Scene.from_arrays(p, t, albedo=rgb_albedo, device=device)
    T = pprt.bake(scene, level=3, bounces=1)
    reference = T.relight(env)
    scale = np.abs(reference).max()
    for order in (3, 5):  # the light has bands 0..2 only
        shader = np.einsum("vic,ic->vc", T.sh(order), env.sh(order))
        # the map is a point sampling of the band-limited L: its content beyond band 2 (above: ~1e-5
        # of its coefficients) and the lat-long cells' slivers (~1e-4 of a texel) stay below 1e-4
        # (measured 3e-6)
        np.testing.assert_allclose(shader, reference, atol=1e-4 * scale)
    # without band 2 (x z in green) the shader misses ~2% of the light: the comparison can fail
    shader2 = np.einsum("vic,ic->vc", T.sh(2), env.sh(2))
    assert np.abs(shader2 - reference)[:, 1].max() > 1e-2 * scale


def test_transport_sh_layout_and_grey_channels(device):
    p, t = bumpy(1)
    T = pprt.bake(pprt.Scene.from_arrays(p, t, device=device), level=1, bounces=0)
    sh = T.sh(3)
    assert sh.shape == (T.vertex_count, 9, 3) and sh.dtype == np.float32
    np.testing.assert_array_equal(sh[:, :, 0], sh[:, :, 1])
    np.testing.assert_array_equal(sh[:, :, 0], sh[:, :, 2])
    # band 0 is exact at any level: Ybar_0 = Y0 on every cell, so t_0 = Y0 * sum_j T_j
    dense = T.to_numpy()[0]
    np.testing.assert_allclose(sh[:, 0, 0], 0.5 / np.sqrt(np.pi) * dense.sum(axis=1), rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("order", [1, 11, 0])
def test_bad_orders_are_refused_with_the_value(device, order):
    p, t = bumpy(1)
    T = pprt.bake(pprt.Scene.from_arrays(p, t, device=device), level=0, bounces=0)
    env = pprt.Environment.constant(1.0, device=device)
    for call in (T.sh, env.sh):
        with pytest.raises(pprt.Error) as info:
            call(order)
        assert info.value.code == pprt.ErrorCode.INVALID_ARGUMENT
        assert f"SH order {order} is not in 2..10" in info.value.message
