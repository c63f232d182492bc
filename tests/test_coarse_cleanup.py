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
