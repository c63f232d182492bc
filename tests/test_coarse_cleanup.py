"""Stage I's export clean-up (hairlib.coarse.cleanup): the domain and the connected components."""

from __future__ import annotations

import numpy as np
import pytest

from hairlib.coarse.cleanup import keep_components, restrict_to_domain


def _balls(res: int, balls: list[tuple[tuple[float, float, float], float]]) -> np.ndarray:
    """SDF (union) of balls (centre, radius) over [-1, 1]^3."""
    a = np.linspace(-1, 1, res)
    X = np.stack(np.meshgrid(a, a, a, indexing="ij"), -1)
    return np.min([np.linalg.norm(X - np.array(c), axis=-1) - r for c, r in balls], 0).astype(np.float32)


def test_keep_components_drops_the_small_ball_and_keeps_the_big_one():
    sdf = _balls(40, [((-0.3, 0, 0), 0.5), ((0.7, 0.6, 0.6), 0.12)])
    out, info = keep_components(sdf, 1.0, 0.05)
    assert info["components"] == 2 and info["kept"] == 1
    big_only = _balls(40, [((-0.3, 0, 0), 0.5)])
    # the big ball's interior is untouched, the small one is gone (nothing negative near its centre)
    np.testing.assert_array_equal(out[big_only < 0], sdf[big_only < 0])
    assert (out[sdf >= 0] == sdf[sdf >= 0]).all()
    assert (out < 0).sum() == (big_only < 0).sum()
    assert info["removed_voxels"] == int(((sdf < 0) & (big_only >= 0)).sum()) > 0
    assert out.min() < 0 and (out[(sdf < 0) & (big_only >= 0)] >= 0.05).all()


def test_keep_components_fraction_keeps_components_above_it():
    sdf = _balls(40, [((-0.3, 0, 0), 0.5), ((0.7, 0.6, 0.6), 0.2)])
    vol_small = ((_balls(40, [((0.7, 0.6, 0.6), 0.2)]) < 0).sum() / (_balls(40, [((-0.3, 0, 0), 0.5)]) < 0).sum())
    out_keep, info = keep_components(sdf, 0.5 * vol_small, 0.05)
    assert info["kept"] == 2 and info["removed_voxels"] == 0
    np.testing.assert_array_equal(out_keep, sdf)
    _, info = keep_components(sdf, 2.0 * vol_small, 0.05)
    assert info["kept"] == 1
    out_all, info = keep_components(sdf, 0.0, 0.05)
    np.testing.assert_array_equal(out_all, sdf)


def test_keep_components_touching_diagonally_is_one_component():
    sdf = np.ones((6, 6, 6), np.float32)
    sdf[1, 1, 1] = sdf[2, 2, 2] = -1  # corner neighbours: one component under 26-connectivity
    sdf[4, 4, 4] = -1
    sdf[4, 4, 5] = -1
    sdf[5, 4, 4] = -1
    out, info = keep_components(sdf, 1.0, 0.1)
    assert info["components"] == 2
    assert out[4, 4, 4] < 0 and out[1, 1, 1] > 0 and out[2, 2, 2] > 0


def test_restrict_to_domain_empties_the_outside_only():
    sdf = _balls(30, [((0, 0, 0), 0.8)])
    a = np.linspace(-1, 1, 30)
    inside = (a[:, None, None] < 0.2) & np.ones((30, 30, 30), bool)  # domain: x < 0.2
    out, removed = restrict_to_domain(sdf, inside, 0.07)
    assert removed == int(((sdf < 0) & ~inside).sum()) > 0
    np.testing.assert_array_equal(out[inside], sdf[inside])
    assert (out[~inside] >= 0.07).all()
    with pytest.raises(ValueError, match="inside"):
        restrict_to_domain(sdf, inside[:-1], 0.07)
    with pytest.raises(ValueError, match="min_fraction"):
        keep_components(sdf, 1.5, 0.1)


def test_extend_bust_to_head_keeps_the_old_samples_and_fills_the_new_ones_with_the_mesh_sdf():
    """A 0.07 m sphere centred 0.08 m below the centre of a 0.2 m cube: the grown grid holds the sphere's whole box at
    the cube's voxel size, keeps the cube's samples where they were, and the new samples are the
    sphere's signed distance (analytic answer, up to the icosphere's faceting)."""
    import trimesh

    from hairlib.coarse.export import extend_bust_to_head, marching_cubes_mesh

    lo, hi, n = np.full(3, -0.1), np.full(3, 0.1), 21
    centre, radius = np.array([0.0, -0.08, 0.0]), 0.07
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    sphere.apply_translation(centre)
    a = np.linspace(-0.1, 0.1, n)
    X = np.stack(np.meshgrid(a, a, a, indexing="ij"), -1)
    old = (np.linalg.norm(X - centre, axis=-1) - radius).astype(np.float32) + 1.0  # marked: +1 m
    sdf, lo2, hi2, info = extend_bust_to_head(old, lo, hi, sphere, pad_voxels=2)
    voxel = 0.2 / (n - 1)
    assert np.allclose((hi2 - lo2) / (np.array(sdf.shape) - 1), voxel)
    assert np.all(lo2 <= sphere.bounds[0] - 2 * voxel + 1e-9) and np.all(hi2 >= sphere.bounds[1] + 2 * voxel - 1e-9)
    # the cube already held x and z with room; only y grows, and only downwards
    assert info["grown_voxels"] == {"x": [0, 0], "y": [7, 0], "z": [0, 0]}
    assert sdf.shape == (n, n + 7, n) and info["new_points"] == n * 7 * n
    assert np.array_equal(sdf[:, 7:, :], old)
    a2 = [np.linspace(lo2[k], hi2[k], sdf.shape[k]) for k in range(3)]
    Y = np.stack(np.meshgrid(*a2, indexing="ij"), -1)[:, :7, :]
    truth = np.linalg.norm(Y - centre, axis=-1) - radius
    assert np.abs(sdf[:, :7, :] - truth).max() < 1e-3  # icosphere facets: 2,562 vertices
    assert (sdf[:, :7, :] < 0).any() and (sdf[:, :7, :] > 0).any()
    # the joined grid is one closed surface once the old samples are the sphere's too
    joined, _, _, _ = extend_bust_to_head(old - 1.0, lo, hi, sphere, pad_voxels=2)
    mesh = marching_cubes_mesh(joined, lo2, hi2)
    vol = 4 / 3 * np.pi * radius ** 3
    assert mesh.is_watertight and abs(mesh.volume - vol) < 0.05 * vol


def test_bust_extent_head_needs_the_grid_backend_with_the_head_prior():
    from dataclasses import replace

    from hairlib.coarse.config import PROFILES

    for bad in ({"backend": "mlp"}, {"bust_init": "sphere"}):
        with pytest.raises(ValueError, match="coarse.bust_extent"):
            replace(PROFILES["preview"], **bad).validate()
    replace(PROFILES["preview"], bust_init="sphere", bust_extent="domain").validate()
    assert PROFILES["paper"].bust_extent == "domain" and PROFILES["preview"].bust_extent == "head"
