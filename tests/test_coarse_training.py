"""Stage I training on the analytic two-sphere subject (tests/_coarse_scene.py): the loss falls,
a resumed run ends where an uninterrupted one ends, a NaN stops the run naming the step and every
loss term, bad views are dropped, camera refinement moves perturbed poses towards the truth, and
the entry function writes the contract's files."""

from __future__ import annotations

import json
import logging
import math
import shutil
from dataclasses import replace

import numpy as np
import pytest
import torch

import _coarse_scene as cs
from hairlib.coarse.config import PROFILES
from hairlib.coarse.data import load_coarse_data
from hairlib.coarse.trainer import CoarseTrainer

torch.set_num_threads(1)
CPU = torch.device("cpu")
FAST = replace(PROFILES["test"], images_per_batch=2, rays_per_image=32, iterations=24, checkpoint_every=6,
               log_every=6, grid_upsample_at=(0.5,), dir_start=0.25, bound_scale=1.0)


@pytest.fixture(scope="module")
def subject(tmp_path_factory):
    return cs.write_subject(tmp_path_factory.mktemp("coarse") / "subj", n_views=5, size=32)


@pytest.fixture(scope="module")
def data(subject):
    return load_coarse_data(*cs.dirs(subject), FAST, CPU)


def test_data_in_the_unit_frame(data):
    assert data.radius == pytest.approx(0.2)
    assert len(data.train) == 4 and data.val == [1]
    # the head mesh samples lie on the head sphere (radius 0.08 m = 0.4 unit)
    assert torch.allclose(data.head_pts.norm(dim=-1), torch.full((len(data.head_pts),), 0.4), atol=0.01)
    assert bool(data.head_inside[12, 12, 12]) and not bool(data.head_inside[0, 0, 0])
    # cameras: the world origin projects to the image centre
    uv, z = data.cams.project(torch.zeros(1, 3))
    assert torch.allclose(uv, torch.full_like(uv, 15.5), atol=1e-3)
    assert torch.allclose(z, torch.full_like(z, 0.45 * math.hypot(1, 0.15 / 0.45) / 0.2), atol=1e-3)


def test_bound_scale_grows_the_volume(subject):
    d = load_coarse_data(*cs.dirs(subject), replace(FAST, bound_scale=1.4), CPU)
    assert d.radius == pytest.approx(0.28)
    assert torch.allclose(d.head_pts.norm(dim=-1), torch.full((len(d.head_pts),), 0.08 / 0.28), atol=0.01)


def test_few_steps_lower_the_loss(data, tmp_path):
    tr = CoarseTrainer(data, replace(FAST, iterations=30, dir_start=1.0, checkpoint_every=1000), tmp_path, CPU)
    tot = [tr.train_step()["total"] for _ in range(30)]
    assert np.mean(tot[-5:]) < 0.8 * np.mean(tot[:5])


def test_resume_equals_uninterrupted(data, tmp_path):
    a = CoarseTrainer(data, FAST, tmp_path / "a", CPU)
    a.train()
    b = CoarseTrainer(data, FAST, tmp_path / "b", CPU)
    b.train(stop_after=9)  # checkpoints at 6 (after the 24 -> grid change at step 12? no: before it)
    assert b.step == 9
    c = CoarseTrainer(data, FAST, tmp_path / "b", CPU)  # a fresh process would do this
    assert c.resume() == 6
    c.train()
    assert c.step == a.step == FAST.iterations
    sa, sc = a.model.state_dict(), c.model.state_dict()
    assert sa.keys() == sc.keys()
    for k in sa:
        assert torch.allclose(sa[k], sc[k], atol=1e-6), k
    assert a.fields.resolution == FAST.grid_res[-1]
    assert [r["total"] for r in a.curve] == pytest.approx([r["total"] for r in c.curve], abs=1e-6)


def test_nan_stops_the_run_naming_step_and_terms(data, tmp_path):
    from hairlib.prior.training import TrainingDiverged

    tr = CoarseTrainer(data, FAST, tmp_path, CPU)
    tr.train_step()
    with torch.no_grad():
        tr.fields.colour_net[0].weight.fill_(float("nan"))
    with pytest.raises(TrainingDiverged) as e:
        tr.train_step()
    msg = str(e.value)
    assert "step 1" in msg
    for term in ("color=", "mask=", "eikonal=", "head=", "dir=", "total="):
        assert term in msg


def test_bad_views_are_dropped_and_too_few_stop(subject, tmp_path, caplog):
    s = tmp_path / "subj"
    shutil.copytree(subject, s)
    (s / "masks" / "hair" / "002.png").unlink()
    from hairlib.preprocess.orientation import OrientationMap, save_orientation

    z = np.zeros((32, 32), np.float32)
    save_orientation(s / "orientation" / "003.npz", OrientationMap(z, z + 2, z))
    with caplog.at_level(logging.WARNING, logger="hairlib.coarse"):
        d = load_coarse_data(*cs.dirs(s), FAST, CPU)
    assert d.names == ["000", "001", "004"]
    assert "002" in caplog.text and "003" in caplog.text
    with pytest.raises(ValueError, match="min_views"):
        load_coarse_data(*cs.dirs(s), replace(FAST, min_views=3), CPU)


def test_mlp_backend_geometric_init_and_step(data, tmp_path):
    cfg = replace(FAST, backend="mlp", mlp_hidden=128, mlp_layers=8, mlp_skip=4, mlp_feature=32)
    tr = CoarseTrainer(data, cfg, tmp_path, CPU)
    x = torch.randn(64, 3)
    x = x / x.norm(dim=-1, keepdim=True) * torch.linspace(0, 1, 64)[:, None]
    h, b = (v.detach() for v in tr.fields.sdf(x))
    # geometric initialisation: a roughly spherical SDF, negative at the centre, positive near the unit sphere
    r = x.norm(dim=-1)
    assert float(h[0]) < 0 < float(h[-1]) and float(b[0]) < 0 < float(b[-1])
    assert float(torch.corrcoef(torch.stack([h, r]))[0, 1]) > 0.85  # measured 0.91 at width 128
    out = tr.fields(x)
    gn = out.grad_hair.norm(dim=-1)[r > 0.5]  # autograd gradients, about unit away from the centre
    assert float(gn.min()) > 0.4 and float(gn.max()) < 1.6
    assert out.feat_hair.shape == (64, cfg.mlp_feature) and out.beta.shape == (64, 3)
    vals = [tr.train_step() for _ in range(3)]
    assert all(math.isfinite(v["total"]) for v in vals)


def _truth_fields(cfg, res=40, inv_s=400.0):
    """Grid fields holding the subject's exact SDFs (unit frame: metres / 0.2), frozen."""
    from hairlib.coarse.fields_grid import GridFields

    f = GridFields(replace(cfg, grid_res=(res,), grid_upsample_at=()), res)
    a = torch.linspace(-1, 1, res)
    X = torch.stack(torch.meshgrid(a, a, a, indexing="ij"), -1)
    with torch.no_grad():
        f.sdf_hair.copy_((X - torch.tensor(cs.HAIR_C / 0.2, dtype=torch.float32)).norm(dim=-1) - cs.HAIR_R / 0.2)
        f.sdf_bust.copy_((X - torch.tensor(cs.HEAD_C / 0.2, dtype=torch.float32)).norm(dim=-1) - cs.HEAD_R / 0.2)
        f.variance.fill_(math.log(inv_s) / 10)
    for p in f.parameters():
        p.requires_grad_(False)
    return f


def _reprojection_px(a, b, pts):
    """Mean pixel distance (V,) between the projections of pts (N, 3) by two camera batches."""
    ua, _ = a.project(pts)
    ub, _ = b.project(pts)
    return (ua - ub).norm(dim=-1).mean(-1)


def test_camera_refinement_moves_perturbed_poses_towards_the_truth(subject):
    """Fields frozen at the true SDFs, poses perturbed by about 2 px: learning the corrections from
    the mask loss brings the reprojection of the object's surface points back towards the truth
    (pose components the spheres leave unobservable do not count in this error)."""
    from hairlib.coarse.refine import so3_exp
    from hairlib.geometry.cameras import CameraBatch

    cfg = replace(FAST, refine_cameras=True, refine_until=1.0, w_color=0.0, w_dir=0.0, w_head=0.0, w_eikonal=0.0,
                  w_tv=0.0, w_tv_bust=0.0, w_mask=1.0, lr_pose=1e-2, images_per_batch=4, rays_per_image=64, iterations=40,
                  warmup=1, lr_final=0.2, n_samples=24, n_importance=16, up_sample_steps=2, cos_anneal=0)
    data = load_coarse_data(*cs.dirs(subject), cfg, CPU)
    truth = data.cams
    g = torch.Generator().manual_seed(3)
    n = len(truth)
    w = torch.randn(n, 3, generator=g) * 0.04
    dt = torch.randn(n, 3, generator=g) * 0.05
    w[0], dt[0] = 0, 0  # the anchor view
    dR = so3_exp(w)
    data.cams = CameraBatch(truth.K, dR @ truth.R, torch.einsum("bij,bj->bi", dR, truth.t) + dt, truth.width,
                            truth.height)
    tr = CoarseTrainer(data, cfg, subject.parent / "refine_run", CPU)
    tr.fields = _truth_fields(cfg, inv_s=100.0)
    tr.model["fields"] = tr.fields
    tr._build_optimizer()
    # points on both spheres, unit frame
    u = torch.randn(400, 3, generator=g)
    u = u / u.norm(dim=-1, keepdim=True)
    pts = torch.cat([u[:200] * cs.HAIR_R / 0.2 + torch.tensor(cs.HAIR_C / 0.2, dtype=torch.float32),
                     u[200:] * cs.HEAD_R / 0.2 + torch.tensor(cs.HEAD_C / 0.2, dtype=torch.float32)])
    e0 = _reprojection_px(data.cams, truth, pts)
    for _ in range(cfg.iterations):
        tr.train_step()
    with torch.no_grad():
        e1 = _reprojection_px(tr.cameras(), truth, pts)
    moved = [v for v in data.train if v != 0]  # trained views but the anchor
    assert float(e0[moved].mean()) > 1.0  # the perturbation is visible (pixels)
    assert float(e1[moved].mean()) < 0.6 * float(e0[moved].mean())  # measured 1.22 -> 0.46 px


def test_entry_writes_the_contract(subject, tmp_path):
    from hairlib.coarse.grids import load_grid
    from hairlib.pipeline.coarse import coarse

    cfg = replace(FAST, iterations=12, checkpoint_every=6)
    out = coarse(*cs.dirs(subject), tmp_path / "coarse", cfg, run_root=tmp_path / "runs")
    for name in ("hair_sdf.npz", "bust_sdf.npz", "hair.ply", "bust.ply", "config.json", "metrics.json",
                 "renders/001.png"):
        assert (out / name).is_file(), name
    assert list((out / "checkpoints").glob("ckpt_step12.pt"))
    hair = load_grid(out / "hair_sdf.npz")
    assert hair.orientation is not None and hair.shape == (cfg.export_resolution,) * 3
    assert np.allclose(hair.bbox_min.numpy(), -0.2) and np.allclose(hair.bbox_max.numpy(), 0.2)
    m = json.loads((out / "metrics.json").read_text())
    assert m["steps"] == 12 and m["val_views"] == ["001"] and 0 <= m["hair_iou"] <= 1
    assert json.loads((out / "config.json").read_text())["iterations"] == 12
    # the export clean-up ran: the bust keeps one component, and no hair or bust is left outside the domain
    cu = m["cleanup"]
    assert cu["components"]["bust"]["kept"] == min(1, cu["components"]["bust"]["components"])
    assert set(cu["outside_domain_voxels"]) == {"hair", "bust"}
    bust = load_grid(out / "bust_sdf.npz")
    from scipy import ndimage
    assert ndimage.label(bust.sdf.numpy() < 0, structure=np.ones((3, 3, 3)))[1] <= 1
    # a second call with the same settings resumes the finished run instead of training again
    out2 = coarse(*cs.dirs(subject), tmp_path / "coarse2", cfg, run_root=tmp_path / "runs")
    assert json.loads((out2 / "metrics.json").read_text())["curve"] == m["curve"]


def test_oracle_backend_dispatches(subject, tmp_path, monkeypatch):
    import hairlib.coarse.oracle as oracle
    from hairlib.pipeline.coarse import coarse

    calls = []

    def fake(scene_dir, head_dir, out_dir, cfg):
        calls.append((scene_dir, head_dir))
        (out_dir / "hair_sdf.npz").write_bytes(b"")

    monkeypatch.setattr(oracle, "build_oracle", fake)
    out = coarse(*cs.dirs(subject), tmp_path / "c", replace(FAST, backend="oracle", write_refined_masks=False))
    assert calls and (out / "hair_sdf.npz").exists() and (out / "config.json").exists()
