"""Head-fit backend `mesh` (hairlib.head.fit_mesh): known-answer fit of a transformed template copy, and a
bust that is not the template, in a +Z-up frame facing -Y."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import trimesh
from scipy.spatial.transform import Rotation

from hairlib.head.fit_mesh import MeshFitSettings, candidate_rotations, fit_head_to_mesh, fit_mesh_dir, read_target
from hairlib.head.template import template_head

#: smaller than the defaults so the tests run in seconds; the defaults fit tighter
FAST = MeshFitSettings(target_samples=4000, model_samples=2500, search_samples=400, search_iters=8,
                       refine_starts=2, icp_iters=12, rounds=5, lbfgs_iters=40)

# +Z up with the face towards -Y (model +y -> world +z, model +z -> world -y), then 17 deg about world z
R_TRUE = Rotation.from_euler("z", 17, degrees=True).as_matrix() @ Rotation.from_euler("x", 90, degrees=True).as_matrix()


@pytest.fixture(autouse=True)
def one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def test_candidate_rotations_are_proper_and_include_the_truth():
    rng = np.random.default_rng(0)
    P = rng.normal(size=(500, 3)) * [3.0, 2.0, 1.0]
    Rt = Rotation.from_euler("xyz", [30, -50, 70], degrees=True).as_matrix()
    cands = candidate_rotations(P, P @ Rt.T)
    assert len(cands) == 48
    assert all(np.allclose(R @ R.T, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0 for _, R in cands)
    # one of the principal-axis starts is the true rotation (up to the PCA's own accuracy)
    assert min(np.degrees(Rotation.from_matrix(R @ Rt.T).magnitude()) for _, R in cands) < 1.0


def test_template_copy_rotated_scaled_shaped_is_recovered():
    m = template_head()
    beta = np.random.default_rng(1).normal(size=m.num_shape)
    s, t = 3.7, np.array([0.3, -1.2, 2.0])  # another unit (3.7 units per metre) and origin
    target = s * m.shaped_vertices(beta) @ R_TRUE.T + t
    fit = fit_head_to_mesh(trimesh.Trimesh(target, m.f, process=False), m, settings=FAST)
    R = fit.model_to_world[:3, :3] / fit.scale
    assert np.degrees(Rotation.from_matrix(R @ R_TRUE.T).magnitude()) < 1.0
    assert fit.scale == pytest.approx(s, rel=0.01)
    err = np.linalg.norm(fit.vertices - target, axis=1) / s  # model metres
    assert np.median(err) < 0.0006 and np.percentile(err, 99) < 0.003
    # the shape components that move the surface by millimetres are recovered (head width, depth,
    # neck length, shoulder width); chin, nose and jaw move it by tens of microns and are not identifiable
    big = [0, 1, 7, 8]
    assert np.abs(fit.betas[big] - beta[big]).max() < 0.3
    # and the fit beats the template's own shape at the recovered pose
    assert fit.chamfer < 0.01 * s


def ellipsoid_bust(n: int = 72) -> trimesh.Trimesh:
    """A bust that is not the template: ellipsoid head, neck, shoulders and a nose, +Z up, face towards -Y (metres)."""
    parts = [((0.0, 0.0, 0.0), (0.078, 0.098, 0.112)),      # head
             ((0.0, 0.01, -0.13), (0.052, 0.052, 0.09)),      # neck
             ((0.0, 0.02, -0.25), (0.21, 0.11, 0.075)),       # shoulders
             ((0.0, -0.098, -0.015), (0.014, 0.03, 0.024))]   # nose, on the -Y side
    lo, hi = np.array([-0.24, -0.16, -0.33]), np.array([0.24, 0.16, 0.14])
    ax = [np.linspace(lo[a], hi[a], n) for a in range(3)]
    X = np.stack(np.meshgrid(*ax, indexing="ij"), -1)
    f = np.min([np.linalg.norm((X - c) / np.asarray(r), axis=-1) - 1.0 for c, r in parts], axis=0)
    from skimage.measure import marching_cubes

    v, faces, _, _ = marching_cubes(f, 0.0, spacing=tuple((hi - lo) / (n - 1)))
    return trimesh.Trimesh(v + lo, faces, process=False)


def test_ellipsoid_bust_gets_its_scalp_on_the_upper_back(tmp_path):
    bust = ellipsoid_bust()
    path = tmp_path / "bust.ply"
    bust.export(path)
    fit = fit_mesh_dir(None, path, tmp_path / "head", settings=FAST)
    out = tmp_path / "head"
    for name in ("head.obj", "scalp.obj", "scalp_uv.npz", "fit.json", "transform.json"):
        assert (out / name).is_file(), name
    info = json.loads((out / "fit.json").read_text())
    assert info["backend"] == "mesh" and info["scene_units"] == "m"
    tr = json.loads((out / "transform.json").read_text())
    assert tr["scene_to_metres"] == 1.0
    with np.load(out / "scalp_uv.npz") as z:
        sv, uv = z["vertices"], z["uv"]
    assert np.isfinite(uv).all() and uv.min() >= 0 and uv.max() <= 1
    # head centre (0, 0, 0): the scalp is above it (+Z) and mostly behind it (+Y, away from the nose)
    assert np.median(sv[:, 2]) > 0.03
    assert np.median(sv[:, 1]) > 0.0
    assert (sv[:, 2] > -0.03).mean() > 0.95
    # and it lies on the target's surface
    d = np.abs(trimesh.proximity.signed_distance(bust, sv[::20]))
    assert np.median(d) < 0.008
    # the fitted face looks towards -Y: the model's +z axis maps to about world -y
    fwd = fit.model_to_world[:3, :3] @ np.array([0.0, 0.0, 1.0])
    assert fwd[1] / np.linalg.norm(fwd) < -0.8


def test_point_cloud_and_bad_inputs(tmp_path):
    np.save(tmp_path / "p.npy", np.random.default_rng(0).normal(size=(100, 3)))
    assert read_target(tmp_path / "p.npy").shape == (100, 3)
    with pytest.raises(ValueError, match="head.mesh"):
        read_target(tmp_path / "missing.obj")
    np.save(tmp_path / "few.npy", np.zeros((5, 3)))
    with pytest.raises(ValueError, match="N >= 20"):
        fit_head_to_mesh(read_target(tmp_path / "few.npy"), template_head())
