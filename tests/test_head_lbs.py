"""FLAME-style LBS in torch: rest pose, rigid global rotation, joint rotation, correctives, gradients."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh
from scipy.spatial.transform import Rotation

from hairlib.head.lbs import HeadLayer, batch_rodrigues
from hairlib.head.model import FLAME_KINTREE, HeadModel
from hairlib.head.template import template_head


def tiny_model(seed: int = 0, posedirs_scale: float = 0.01) -> HeadModel:
    """An icosphere (42 vertices) with random FLAME-layout blendshapes, regressor and weights."""
    rng = np.random.default_rng(seed)
    mesh = trimesh.creation.icosphere(subdivisions=1, radius=0.1)
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    V, J, S = len(v), 5, 4
    reg = rng.random((J, V))
    reg /= reg.sum(1, keepdims=True)
    w = rng.random((V, J)) ** 3
    w /= w.sum(1, keepdims=True)
    uv = np.full((V, 2), np.nan)
    scalp = np.arange(5)
    uv[np.unique(f[scalp])] = rng.random((len(np.unique(f[scalp])), 2))
    return HeadModel(
        v_template=v, f=f, shapedirs=0.01 * rng.normal(size=(V, 3, S)),
        posedirs=posedirs_scale * rng.normal(size=(V, 3, 9 * (J - 1))), J_regressor=reg, weights=w,
        kintree_table=FLAME_KINTREE.copy(), lmk_faces_idx=rng.integers(0, len(f), 68),
        lmk_bary_coords=rng.dirichlet(np.ones(3), 68), scalp_faces=scalp, scalp_uv=uv, name="tiny",
    )


def test_rodrigues_matches_scipy(rng):
    r = rng.normal(size=(20, 3))
    r[0] = 0.0
    R = batch_rodrigues(torch.tensor(r, dtype=torch.float64)).numpy()
    assert np.allclose(R, Rotation.from_rotvec(r).as_matrix(), atol=1e-7)
    with pytest.raises(ValueError, match="axis-angle"):
        batch_rodrigues(torch.zeros(3, 4))


def test_zero_pose_betas_gives_template():
    for model in (tiny_model(), template_head()):
        layer = HeadLayer(model, dtype=torch.float64)
        B = 2
        out = layer(torch.zeros(B, model.num_shape), torch.zeros(B, 15), torch.zeros(B, 3), torch.ones(B, 1))
        assert out.shape == (B, len(model.v_template), 3)
        assert np.allclose(out[1].numpy(), model.v_template, atol=1e-12)


def test_matches_shaped_vertices_and_landmarks(rng):
    model = template_head()
    layer = HeadLayer(model, dtype=torch.float64)
    betas = rng.normal(size=model.num_shape)
    out = layer(torch.tensor(betas[None]))[0].numpy()
    assert np.allclose(out, model.shaped_vertices(betas), atol=1e-12)
    lmk = layer.landmarks(torch.tensor(out[None]))[0].numpy()
    assert np.allclose(lmk, model.landmarks(out), atol=1e-12)
    # fewer betas than components: the rest are zero
    out3 = layer(torch.tensor(betas[None, :3]))[0].numpy()
    assert np.allclose(out3, model.shaped_vertices(betas[:3]), atol=1e-12)


def test_global_rotation_rotates_all_vertices(rng):
    model = tiny_model()
    layer = HeadLayer(model, dtype=torch.float64)
    rv = np.array([0.3, -0.5, 0.2])
    pose = np.zeros(15)
    pose[:3] = rv
    s, t = 1.3, np.array([0.1, -0.2, 0.5])
    out = layer(torch.zeros(1, 4), torch.tensor(pose[None]), torch.tensor(t[None]), torch.tensor([[s]]))[0].numpy()
    R = Rotation.from_rotvec(rv).as_matrix()
    J0 = model.J_regressor[0] @ model.v_template
    expect = s * ((model.v_template - J0) @ R.T + J0) + t
    assert np.allclose(out, expect, atol=1e-10)
    # rigid: pairwise distances scale by s exactly
    d_in = np.linalg.norm(model.v_template[:, None] - model.v_template[None], axis=-1)
    d_out = np.linalg.norm(out[:, None] - out[None], axis=-1)
    assert np.allclose(d_out, s * d_in, atol=1e-10)


def test_child_joint_rotation_and_pose_correctives():
    model = tiny_model(posedirs_scale=0.0)
    V = len(model.v_template)
    w = np.zeros((V, 5))
    w[: V // 2, 0] = 1.0  # first half on the root, second half on the neck
    w[V // 2:, 1] = 1.0
    model.weights = w
    layer = HeadLayer(model, dtype=torch.float64)
    rv = np.array([0.0, 0.0, 0.7])
    pose = np.zeros(15)
    pose[3:6] = rv
    out = layer(torch.zeros(1, 4), torch.tensor(pose[None]))[0].numpy()
    J1 = model.J_regressor[1] @ model.v_template
    R = Rotation.from_rotvec(rv).as_matrix()
    assert np.allclose(out[: V // 2], model.v_template[: V // 2], atol=1e-12)
    assert np.allclose(out[V // 2:], (model.v_template[V // 2:] - J1) @ R.T + J1, atol=1e-10)
    # pose correctives: a jaw rotation on vertices skinned to the root only moves them by posedirs @ vec(R - I)
    rng = np.random.default_rng(3)
    model.posedirs = rng.normal(size=(V, 3, 36)) * 0.01
    model.weights = np.tile([1.0, 0, 0, 0, 0], (V, 1))
    layer = HeadLayer(model, dtype=torch.float64)
    pose = np.zeros(15)
    pose[6:9] = [0.4, 0.0, 0.0]
    out = layer(torch.zeros(1, 4), torch.tensor(pose[None]))[0].numpy()
    feat = np.zeros(36)
    feat[9:18] = (Rotation.from_rotvec(pose[6:9]).as_matrix() - np.eye(3)).reshape(-1)
    assert np.allclose(out, model.v_template + model.posedirs @ feat, atol=1e-12)


def test_gradcheck_tiny_model():
    model = tiny_model()
    layer = HeadLayer(model, dtype=torch.float64)
    g = torch.Generator().manual_seed(0)
    args = (0.5 * torch.randn(2, 4, generator=g, dtype=torch.float64),
            0.3 * torch.randn(2, 15, generator=g, dtype=torch.float64),
            0.1 * torch.randn(2, 3, generator=g, dtype=torch.float64),
            1.0 + 0.1 * torch.rand(2, 1, generator=g, dtype=torch.float64))
    args = tuple(a.requires_grad_(True) for a in args)
    assert torch.autograd.gradcheck(lambda *a: layer.landmarks(layer(*a)), args, eps=1e-6, atol=1e-6)


def test_bad_inputs():
    model = tiny_model()
    layer = HeadLayer(model)
    with pytest.raises(ValueError, match="betas"):
        layer(torch.zeros(1, 9))
    with pytest.raises(ValueError, match="pose"):
        layer(torch.zeros(1, 4), torch.zeros(1, 14))
    with pytest.raises(ValueError, match="transl"):
        layer(torch.zeros(1, 4), None, torch.zeros(2, 3))
    with pytest.raises(ValueError, match="num_shape"):
        HeadLayer(model, num_shape=9)
    with pytest.raises(ValueError, match="landmarks"):
        layer.landmarks(torch.zeros(1, 5, 3))


def test_vertex_subset_matches_full(rng):
    model = tiny_model()
    layer = HeadLayer(model, dtype=torch.float64)
    args = (torch.tensor(rng.normal(size=(2, 4))), torch.tensor(0.3 * rng.normal(size=(2, 15))),
            torch.tensor(rng.normal(size=(2, 3))), torch.tensor([[1.1], [0.9]]))
    full = layer(*args)
    idx = torch.tensor([3, 7, 0, 41])
    assert torch.allclose(layer(*args, vertex_idx=idx), full[:, idx], atol=1e-12)
    sub = layer(*args, vertex_idx=layer.lmk_vertex_idx)
    assert torch.allclose(layer.landmarks_subset(sub), layer.landmarks(full), atol=1e-12)
