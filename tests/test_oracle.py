"""The oracle coarse backend: known answers on toy strands and an analytic sphere, and the contract
folder on a tiny subject."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from hairlib.coarse.grids import load_grid
from hairlib.coarse.oracle import (OracleConfig, as_oracle_config, bust_field, build_oracle, hair_field,
                                   marching_cubes_mesh, write_visible_surface)
from hairlib.io.strandset import StrandSet


def _grid(sdf, lo, hi, beta=None):
    from hairlib.coarse.grids import SDFGrid

    t = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
    return SDFGrid(t(sdf), t(lo), t(hi), None if beta is None else t(beta))


def test_hair_field_distance_minus_radius_and_tangents() -> None:
    z = np.linspace(0, 0.1, 50)
    strands = StrandSet.from_list([np.stack([np.full_like(z, x), np.zeros_like(z), z], 1) for x in (0.0, 0.05)])
    cfg = OracleConfig(resolution=64, strand_radius=0.004, margin=0.02, point_spacing=0.001)
    sdf, beta, lo, hi = hair_field(strands, cfg)
    g = _grid(sdf, lo, hi, beta)
    q = torch.tensor([[0.0, 0.0, 0.05], [0.0, 0.01, 0.05], [0.025, 0.0, 0.05], [0.05, -0.015, 0.03]])
    d = g.query(q).numpy()
    # on a strand: -r; 1 cm off: 1 cm - r; midway between strands: 2.5 cm - r (trilinear, within a voxel)
    np.testing.assert_allclose(d, [-0.004, 0.006, 0.021, 0.011], atol=0.0015)
    b = g.beta(q).numpy()
    assert np.all(np.abs(b[:, 2]) > 0.99)  # strands run along z


def test_bust_field_signed_distance_of_a_sphere() -> None:
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.1)
    cfg = OracleConfig(resolution=48, margin=0.05, bust_samples=100_000)
    sdf, lo, hi = bust_field(sphere, cfg)
    g = _grid(sdf, lo, hi)
    # (not the centre: trilinear interpolation blunts the distance field's apex there)
    q = torch.tensor([[0.03, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.13, 0.0], [0.0, 0.0, -0.14]])
    np.testing.assert_allclose(g.query(q).numpy(), [-0.07, -0.05, 0.03, 0.04], atol=0.004)
    v, f = marching_cubes_mesh(sdf, lo, hi)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 0.1, atol=0.004)
    with pytest.raises(ValueError, match="zero crossing"):
        marching_cubes_mesh(np.ones((4, 4, 4), np.float32), lo, hi)


def test_as_oracle_config_from_stage_one_config() -> None:
    class Coarse:
        export_resolution = 40

    assert as_oracle_config(Coarse()).resolution == 40
    assert as_oracle_config(None) == OracleConfig()
    with pytest.raises(ValueError, match="resolution"):
        OracleConfig(resolution=2).validate()


def test_build_oracle_contract_folder(tmp_path) -> None:
    from _fine_subject import write_tiny_subject

    root = write_tiny_subject(tmp_path / "s", num_strands=150)
    cfg = OracleConfig(resolution=32, point_spacing=0.002, bust_samples=30_000)
    out = build_oracle(root / "scene", root / "head", root / "coarse", cfg)
    for name in ("hair_sdf.npz", "bust_sdf.npz", "hair.ply", "bust.ply", "config.json", "metrics.json"):
        assert (out / name).is_file(), name
    assert (out / "renders").is_dir() and (out / "checkpoints").is_dir()
    m = json.loads((out / "metrics.json").read_text())
    assert m["hair_inside_fraction_of_gt_points"] > 0.99  # GT points sit inside f_hair (effective radius)
    gh = load_grid(out / "hair_sdf.npz")
    assert gh.orientation is not None
    surf = write_visible_surface(root / "scene", out, root / "head", root / "surface", num_points=500)
    with np.load(surf / "points.npz") as z:
        assert z["points"].shape == (500, 3) and z["normals"].shape == (500, 3)
        np.testing.assert_allclose(np.linalg.norm(z["normals"], axis=1), 1.0, atol=1e-4)
    assert (surf / "scalp.obj").is_file() and (surf / "visible_hair.ply").is_file()


def test_build_oracle_needs_ground_truth(tmp_path) -> None:
    from _fine_subject import write_tiny_subject

    root = write_tiny_subject(tmp_path / "s", num_strands=50)
    (root / "scene" / "gt" / "strands.hair").unlink()
    with pytest.raises(ValueError, match="oracle"):
        build_oracle(root / "scene", root / "head", root / "coarse", OracleConfig(resolution=16))
