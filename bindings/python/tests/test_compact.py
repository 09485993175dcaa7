"""Compact (Haar) transports from Python: compress, relight (numpy and pyopencl), files."""

import numpy as np
import pytest

import pprt


def _haar_face(x, level):
    """The orthonormal non-standard Haar transform of one face (docs/design.md), in numpy."""
    out = np.zeros_like(x, dtype=np.float64)
    cur = x.astype(np.float64)
    for l in range(level - 1, -1, -1):
        g = cur.reshape(4**l, 4)
        a, b, c, d = g.T
        out[4**l : 4 ** (l + 1)] = np.stack([a - b + c - d, a + b - c - d, a - b - c + d], 1).reshape(-1) / 2
        cur = (a + b + c + d) / 2
    out[0] = cur[0]
    return out


def test_compress_budget_and_relight_error(small_transport, device):
    level, cells = small_transport.level, small_transport.cell_count
    rng = np.random.default_rng(4)
    light = rng.uniform(0.0, 1.0, (cells, 3)).astype(np.float32)
    light[7] = 300.0  # a small bright source
    exact = small_transport.relight(light)
    errors = []
    for keep in (4, 16, 64):
        c = small_transport.compress(keep=keep)
        assert c.compact and not small_transport.compact
        assert c.shape == small_transport.shape
        rows = small_transport.channels * small_transport.vertex_count
        assert c.coefficient_count == keep * rows
        assert c.stored_bytes < small_transport.stored_bytes == small_transport.nbytes
        got = c.relight(light)
        errors.append(np.linalg.norm(got - exact) / np.linalg.norm(exact))
        # The relight is the dot product of the reconstruction (an independent numpy sum).
        rec = c.to_numpy()
        ref = np.einsum("cvj,jc->vc", rec, light) if rec.shape[0] == 3 else rec[0] @ light
        np.testing.assert_allclose(got, ref, rtol=1e-4, atol=1e-5)
    assert errors[0] > errors[1] > errors[2]


def test_reconstruction_is_the_best_n_term_approximation(small_transport):
    """For the number of coefficients it keeps, the reconstruction's error is the optimal one: the
    energy of all but that many largest Haar coefficients over the whole transport (a numpy sort),
    up to the 16-bit rounding of the values kept."""
    level = small_transport.level
    n = 4**level
    dense = small_transport.to_numpy().reshape(-1, 6 * n).astype(np.float64)
    coeff = np.array([np.concatenate([_haar_face(row[f * n : (f + 1) * n], level) for f in range(6)]) for row in dense])
    magnitudes = np.sort(np.abs(coeff).ravel())[::-1]
    for keep in (4, 24):
        c = small_transport.compress(keep=keep)
        kept = c.coefficient_count
        optimal = np.sqrt(np.sum(magnitudes[kept:] ** 2))
        actual = np.linalg.norm(c.to_numpy().reshape(dense.shape) - dense)
        # Half a step per kept value, each row's step its largest kept magnitude / 32767.
        rounding = np.sqrt(np.sum((0.5 * np.abs(coeff).max(axis=1) / 32767) ** 2 * keep * 2))
        assert optimal - 1e-7 <= actual <= optimal * 1.0001 + rounding, (keep, actual, optimal, rounding)


def test_compact_file_and_errors(small_transport, tmp_path, device):
    c = small_transport.compress(error=0.02)
    path = tmp_path / "c.pprt"
    c.save(path)
    loaded = pprt.Transport.load(path, device=device)
    assert loaded.compact
    light = np.ones((c.cell_count, 3), np.float32)
    np.testing.assert_array_equal(loaded.relight(light), c.relight(light))
    with pytest.raises(pprt.Error, match="give exactly one"):
        small_transport.compress()
    with pytest.raises(pprt.Error, match="keep must be in"):
        small_transport.compress(keep=small_transport.cell_count + 1)
    with pytest.raises(pprt.Error, match="no dense buffer"):
        c.cl_buffer_ptr


def test_bake_compresses_as_it_shades(device):
    """compress_keep: the bake's compact transport equals compressing its dense bake."""
    from conftest import bumpy

    scene = pprt.Scene.from_arrays(*bumpy(2), albedo=0.8, device=device)
    dense = pprt.bake(scene, level=3, bounces=2)
    compact = pprt.bake(scene, level=3, bounces=2, compress_keep=40)
    assert compact.compact and compact.coefficient_count == 40 * compact.vertex_count
    light = np.random.default_rng(2).uniform(0, 1, (compact.cell_count, 3)).astype(np.float32)
    np.testing.assert_array_equal(compact.relight(light), dense.compress(keep=40).relight(light))
    with pytest.raises(pprt.Error, match="compress_keep"):
        pprt.bake(scene, level=3, compress_keep=0.5)
