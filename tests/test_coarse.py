"""Stage I building blocks on analytic fixtures: config, NeuS rendering of known SDFs, losses,
the angle convention, sampling and pose maths (no training here; see test_coarse_training.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from hairlib.coarse.config import PROFILES, CoarseConfig, config_from_dict
from hairlib.coarse.fields_grid import GridFields, sphere_grid
from hairlib.coarse.losses import projected_angle, undirected_angle_error
from hairlib.coarse.renderer import render_image_rays, render_rays
from hairlib.coarse.sampler import sample_pdf, sphere_trace, visual_hull
from hairlib.geometry.cameras import CameraBatch
from hairlib.geometry.rays import near_far_sphere, pixel_rays
from hairlib.io.scene_types import Camera

torch.set_num_threads(1)


def _cam(size=24, dist=3.0, f=None) -> CameraBatch:
    """One camera on +z looking at the origin (unit frame), image y = world -y."""
    f = f or size * 1.5
    K = np.array([[f, 0, (size - 1) / 2], [0, f, (size - 1) / 2], [0, 0, 1.0]])
    R = np.diag([1.0, -1.0, -1.0])  # x_cam = world x, y_cam = world -y (down), z_cam = world -z
    assert abs(np.linalg.det(R) - 1) < 1e-9
    C = np.array([0.0, 0.0, dist])
    return CameraBatch.from_cameras([Camera(K, R, -R @ C, size, size)])


def _fields(cfg: CoarseConfig, r_hair=0.5, c_hair=(0, 0, 0), bust_far=True, res=48) -> GridFields:
    f = GridFields(cfg, res)
    with torch.no_grad():
        a = torch.linspace(-1, 1, res)
        X = torch.stack(torch.meshgrid(a, a, a, indexing="ij"), -1)
        f.sdf_hair.copy_((X - torch.tensor(c_hair)).norm(dim=-1) - r_hair)
        f.sdf_bust.copy_(torch.full((res,) * 3, 5.0) if bust_far else sphere_grid(res, 0.3))
        f.variance.fill_(math.log(3000.0) / 10)
    return f


def test_profiles_validate_and_registered():
    from hairlib.profiles import stage_config

    for name, cfg in PROFILES.items():
        cfg.validate()
        assert stage_config("coarse", name) == cfg
    paper = PROFILES["paper"]
    assert (paper.backend, paper.rays_per_step, paper.n_samples, paper.n_importance, paper.up_sample_steps) == \
        ("mlp", 1024, 64, 64, 4)
    assert (paper.lr, paper.warmup, paper.lr_final, paper.iterations, paper.export_resolution) == \
        (5e-4, 5000, 0.05, 300_000, 256)
    assert (paper.mlp_layers, paper.mlp_hidden, paper.mlp_skip, paper.pe_hair, paper.pe_bust, paper.mlp_feature) == \
        (8, 256, 4, 8, 6, 256)
    assert (paper.w_color, paper.w_mask, paper.w_eikonal, paper.w_head, paper.w_dir) == (1, 0.1, 0.1, 0.1, 0.1)
    assert PROFILES["preview"].backend == PROFILES["test"].backend == "grid"


@pytest.mark.parametrize("overrides, key", [
    ({"backend": "voxels"}, "backend"), ({"iterations": 0}, "iterations"), ({"grid_res": [64, 32]}, "grid_res"),
    ({"grid_upsample_at": [0.2, 0.5]}, "grid_upsample_at"), ({"n_importance": 7}, "n_importance"),
    ({"w_dir": -1.0}, "w_dir"), ({"holdout": [1, 1]}, "holdout"), ({"nonsense": 1}, "nonsense"),
])
def test_config_rejects_bad_values_naming_the_key(overrides, key):
    from hairlib.profiles import stage_config

    with pytest.raises(ValueError, match=key):
        stage_config("coarse", "preview", overrides, "subjects[s].coarse")


def test_config_roundtrip_and_schedule():
    from hairlib.stage_config import config_dict

    cfg = PROFILES["preview"]
    assert config_from_dict(config_dict(cfg)) == cfg
    assert cfg.grid_res_at(0) == cfg.grid_res[0]
    assert cfg.grid_res_at(cfg.iterations - 1) == cfg.grid_res[-1]


def test_sphere_sdf_renders_its_silhouette():
    """A sphere of radius 0.5 seen from distance 3: the accumulated opacity is the analytic disc."""
    cfg = PROFILES["test"]
    f = _fields(cfg)
    cams = _cam(size=32)
    uv = cams.pixel_grid(0).reshape(-1, 2)
    view = torch.zeros(uv.shape[0], dtype=torch.long)
    o, d = pixel_rays(cams, view, uv)
    near, far, hit = near_far_sphere(o, d, torch.zeros(3), 1.0)
    out = render_image_rays(f, o, d, near, far, hit, chunk=300, n_samples=32, n_importance=32, up_sample_steps=2)
    # analytic: the ray's closest approach to the centre is < 0.5
    closest = (o + d * (-(o * d).sum(-1, keepdim=True))).norm(dim=-1)
    truth = closest < 0.5
    pred = out["hair"] > 0.5
    iou = (pred & truth).sum() / (pred | truth).sum()
    assert iou > 0.95
    assert float(out["bust"].max()) < 1e-3  # the bust is far away: no bust opacity
    # depth of the central ray: the sphere's front at distance 2.5
    c = int(torch.argmin(closest))
    assert abs(float(out["depth"][c]) - 2.5) < 0.03
    # chunking does not change the result
    out2 = render_image_rays(f, o, d, near, far, hit, chunk=10_000, n_samples=32, n_importance=32, up_sample_steps=2)
    assert torch.allclose(out["hair"], out2["hair"], atol=1e-5)


def test_blending_splits_hair_and_bust():
    """The bust sphere (r 0.3) inside the hair sphere (r 0.5): front rays see hair only; a hair
    sphere shifted aside leaves rays through the bust alone with bust opacity."""
    cfg = PROFILES["test"]
    f = _fields(cfg, r_hair=0.3, c_hair=(0.6, 0, 0), bust_far=False)
    o = torch.tensor([[0.0, 0.0, 3.0], [0.6, 0.0, 3.0], [-0.9, 0.0, 3.0]])
    d = torch.tensor([[0.0, 0.0, -1.0]]).expand(3, 3)
    near, far, _ = near_far_sphere(o, d, torch.zeros(3), 1.0)
    f.prepare()
    out = render_rays(f, o, d, near, far, n_samples=32, n_importance=32, up_sample_steps=2)
    assert out["bust"][0] > 0.9 and out["hair"][0] < 0.1
    assert out["hair"][1] > 0.9 and out["bust"][1] < 0.1
    assert out["person"][2] < 0.05
    assert torch.all(out["person"] <= 1 + 1e-5)


def test_projected_angle_follows_the_gabor_convention():
    """ANGLE_CONVENTION: angle from image +y towards +x, mod pi; (dx, dy) = (sin a, cos a)."""
    from hairlib.preprocess.orientation import angle_to_direction

    cams = _cam()
    x = torch.zeros(4, 3)
    view = torch.zeros(4, dtype=torch.long)
    # world -y is image +y (down) for this camera; world x maps to image -x or +x: take it from the projection
    uv0, _ = cams.project(torch.zeros(1, 3))
    uvx, _ = cams.project(torch.tensor([[0.01, 0.0, 0.0]]))
    sx = float(torch.sign(uvx[0, 0, 0] - uv0[0, 0, 0]))
    beta = torch.tensor([[0.0, -1.0, 0.0], [sx, 0.0, 0.0], [sx, -1.0, 0.0], [-sx, -1.0, 0.0]])
    a = projected_angle(cams, view, x, beta)
    want = torch.tensor([0.0, math.pi / 2, math.pi / 4, 3 * math.pi / 4])
    assert torch.all(undirected_angle_error(a, want) < 1e-3)
    # the same angles through the orientation module's own direction helper
    d = angle_to_direction(a.numpy())
    assert np.allclose(np.abs(d[2]), [math.sqrt(0.5)] * 2, atol=1e-3)
    # beta and -beta give the same angle
    assert torch.all(undirected_angle_error(a, projected_angle(cams, view, x, -beta)) < 1e-4)


def test_undirected_angle_error_range():
    a = torch.rand(1000) * math.pi
    b = torch.rand(1000) * math.pi
    e = undirected_angle_error(a, b)
    assert float(e.min()) >= 0 and float(e.max()) <= math.pi / 2 + 1e-6
    assert float(undirected_angle_error(torch.tensor([0.01]), torch.tensor([math.pi - 0.01]))) == pytest.approx(0.02, abs=1e-5)


def test_sample_pdf_concentrates_on_the_heavy_section():
    z = torch.linspace(0, 1, 11)[None].repeat(2, 1)
    w = torch.zeros(2, 10)
    w[:, 6] = 1.0
    s = sample_pdf(z, w, 16)
    assert torch.all((s >= 0.6 - 1e-4) & (s <= 0.7 + 1e-4)).item() or float(((s >= 0.6) & (s <= 0.7)).float().mean()) > 0.9


def test_sphere_trace_reaches_the_surface():
    cfg = PROFILES["test"]
    f = _fields(cfg)
    o = torch.tensor([[0.0, 0.0, 3.0], [0.2, 0.1, 3.0]])
    d = torch.tensor([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
    near, far, _ = near_far_sphere(o, d, torch.zeros(3), 1.0)
    x, ok = sphere_trace(lambda p: f.sdf(p)[0], o, d, near, far, 20)
    assert ok.all()
    assert torch.allclose(x.norm(dim=-1), torch.full((2,), 0.5), atol=0.02)


def test_visual_hull_keeps_the_object_and_carves_the_rest():
    cams = _cam(size=32)
    uv = cams.pixel_grid(0).reshape(-1, 2)
    o, d = pixel_rays(cams, torch.zeros(uv.shape[0], dtype=torch.long), uv)
    closest = (o + d * (-(o * d).sum(-1, keepdim=True))).norm(dim=-1)
    person = (closest < 0.5).float().reshape(1, 32, 32)
    hull = visual_hull(cams, person, 24, 1)
    a = torch.linspace(-1, 1, 24)
    X = torch.stack(torch.meshgrid(a, a, a, indexing="ij"), -1)
    inside = X.norm(dim=-1) < 0.45
    assert bool(hull[inside].all())            # nothing of the object is carved
    # outside the silhouette's cylinder but inside the image (views that do not see a voxel do not carve it)
    # (z >= 0: the camera's half of the cube, where 0.8 off-axis is 13 px from the 8 px silhouette)
    far_side = (X[..., :2].norm(dim=-1) > 0.8) & (X[..., :2].abs().max(-1).values < 0.6) & (X[..., 2] >= 0)
    assert not bool(hull[far_side].any())


def test_pose_correction_identity_and_rodrigues():
    from hairlib.coarse.refine import PoseCorrection, pose_errors, so3_exp

    w = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, math.pi / 2], [0.3, -0.2, 0.1]])
    R = so3_exp(w)
    assert torch.allclose(R[0], torch.eye(3), atol=1e-6)
    assert torch.allclose(R[1] @ torch.tensor([1.0, 0, 0]), torch.tensor([0.0, 1.0, 0]), atol=1e-6)
    assert torch.allclose(R @ R.transpose(1, 2), torch.eye(3).expand(3, 3, 3), atol=1e-5)
    cams = CameraBatch(*(torch.cat([getattr(_cam(), k)] * 3) for k in ("K", "R", "t", "width", "height")))
    pc = PoseCorrection(3)
    out = pc(cams)
    ang, dist = pose_errors(out, cams)
    assert float(ang.max()) < 1e-3 and float(dist.max()) < 1e-6


def test_head_sdf_grid_is_the_signed_distance_of_a_ball():
    import trimesh

    from hairlib.coarse.data import head_sdf_grid

    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.1)
    ball.vertices += [0.02, 0.0, 0.0]
    # unit frame: centre (0.02, 0, 0) m, radius 0.2 m -> the ball is the sphere of radius 0.5 at the origin
    sdf = head_sdf_grid(ball, np.array([0.02, 0.0, 0.0]), 0.2, 21)
    a = np.linspace(-1, 1, 21)
    X = np.stack(np.meshgrid(a, a, a, indexing="ij"), -1)
    exact = np.linalg.norm(X, axis=-1) - 0.5
    assert sdf.shape == (21, 21, 21) and sdf.dtype == np.float32
    assert np.abs(sdf - exact).max() < 0.02  # icosphere facets and surface sampling
    assert (np.sign(sdf) == np.sign(exact))[np.abs(exact) > 0.02].all()


def test_grid_fields_init_bust_resamples_the_given_sdf():
    cfg = PROFILES["test"]
    f = GridFields(cfg, res=32)
    src = sphere_grid(33, 0.5)
    f.init_bust(src)
    x = torch.tensor([[0.3, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.8, 0.0], [0.2, -0.3, 0.4]])  # away from the tip at 0
    _, b = f.sdf(x)
    assert torch.allclose(b, x.norm(dim=-1) - 0.5, atol=0.02)
    with pytest.raises(ValueError, match="init_bust"):
        f.init_bust(src[0])
