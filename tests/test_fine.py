"""Stage II parts: differentiable decode and placement (gradient check, numpy agreement), root
sampling, loss known answers, methods, export trimming, training (loss falls, resume, NaN guard)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from hairlib.coarse.grids import SDFGrid
from hairlib.fine.config import ALL_METHODS, METHODS, PROFILES, FineConfig, method_config
from hairlib.fine.decode import ScalpRoots, StrandDecoder, even_root_indices, place_strands, sample_scalp_roots
from hairlib.fine.losses import (SurfaceIndex, hair_extent, loss_chamfer, loss_code, loss_length, loss_orient, loss_vol,
                                 plausible_max_length)
from hairlib.fine.texture import TextureUNet, sample_texture


@pytest.fixture(scope="module")
def head():
    from hairlib.head.template import template_head

    return template_head()


def _sphere_grid(radius: float = 0.1, n: int = 33, half: float = 0.2, beta=(0.0, 0.0, 1.0)) -> SDFGrid:
    ax = torch.linspace(-half, half, n)
    X = torch.stack(torch.meshgrid(ax, ax, ax, indexing="ij"), -1)
    sdf = X.norm(dim=-1) - radius
    o = torch.tensor(beta, dtype=torch.float32).expand(n, n, n, 3).contiguous()
    return SDFGrid(sdf, torch.full((3,), -half), torch.full((3,), half), o)


def test_kd_queries_do_not_depend_on_the_worker_count() -> None:
    from hairlib.fine.losses import nearest_indices

    rng = np.random.default_rng(0)
    pts, q = rng.normal(size=(5000, 3)), rng.normal(size=(3000, 3))
    d1, i1 = nearest_indices(q, pts, workers=1)
    d2, i2 = nearest_indices(q, pts, workers=2)
    np.testing.assert_array_equal(i1, i2)
    np.testing.assert_array_equal(d1, d2)
    surf, before = SurfaceIndex(pts), torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        a = surf.sq_distance(q, 0.05)
        torch.set_num_threads(2)
        b = surf.sq_distance(q, 0.05)
    finally:
        torch.set_num_threads(before)
    np.testing.assert_array_equal(a, b)
    assert np.isfinite(a).any() and np.isinf(a).any()  # the bound leaves some points unmatched


def test_compiled_decoder_matches_eager(head) -> None:
    from _fine_subject import tiny_vae

    vae = tiny_vae()
    roots = sample_scalp_roots(head, head.v_template, 300, seed=0)
    eager, comp = StrandDecoder(vae, roots), StrandDecoder(vae, roots, compile=True)
    Z = torch.randn(vae.latent_dim, 32, 32, requires_grad=True)
    idx = torch.arange(0, 300, 3)
    out = []
    for dec in (eager, comp):
        s, _ = dec(Z, idx)
        (g,) = torch.autograd.grad(s.pow(2).sum(), Z)
        out.append((s.detach(), g))
    torch.testing.assert_close(out[0][0], out[1][0], rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(out[0][1], out[1][1], rtol=1e-3, atol=1e-5)
    with torch.no_grad():  # export path: eager, any chunk size
        torch.testing.assert_close(comp(Z, idx[:7])[0], eager(Z, idx[:7])[0])


def test_loss_length_penalises_only_the_excess() -> None:
    t = torch.linspace(0, 1, 11)[:, None]
    long = (t * torch.tensor([0.3, 0.0, 0.0]))[None]  # 0.3 m
    short = (t * torch.tensor([0.0, 0.1, 0.0]))[None]  # 0.1 m
    s = torch.cat([long, short]).requires_grad_(True)
    L = loss_length(s, max_length=0.2, unit=0.5)
    assert float(L.detach()) == pytest.approx(((0.3 - 0.2) / 0.5) ** 2 / 2, rel=1e-5)  # mean over the two strands
    L.backward()
    assert float(s.grad[0].abs().sum()) > 0 and float(s.grad[1].abs().sum()) == 0.0


def test_hair_extent_of_a_ball_around_one_root() -> None:
    g = _sphere_grid(radius=0.1, n=65, half=0.15)
    root = np.zeros((1, 3))
    # distances of uniform points in a ball of radius r from its centre: P(d <= x) = (x / r)^3
    for q in (0.5, 0.9):
        assert hair_extent(g, root, q) == pytest.approx(0.1 * q ** (1 / 3), abs=0.005)  # within a voxel (4.7 mm)
    assert plausible_max_length(g, root, 2.0, 0.9) == pytest.approx(2 * hair_extent(g, root, 0.9))
    empty = SDFGrid(g.sdf + 1.0, g.bbox_min, g.bbox_max, g.orientation)
    with pytest.raises(ValueError, match="no sample inside"):
        hair_extent(empty, root, 0.9)


def test_place_strands_matches_numpy_unalign(head) -> None:
    from hairlib.prior.alignment import scalp_frames, unalign_strands

    frames = scalp_frames(head)
    rng = np.random.default_rng(0)
    rows = rng.choice(len(frames.face_ids), 7)
    roots = frames.centroids[rows]
    local = rng.normal(size=(7, 5, 3)) * 0.01
    local[:, 0] = 0
    ref = unalign_strands(local, frames, roots, frames.face_ids[rows])
    got = place_strands(torch.as_tensor(local), torch.as_tensor(frames.rotations[rows]), torch.as_tensor(roots))
    np.testing.assert_allclose(got.numpy(), ref, atol=1e-12)


def test_decode_gradcheck(head) -> None:
    from _fine_subject import tiny_vae

    vae = tiny_vae().double()
    roots = sample_scalp_roots(head, head.v_template, 50, seed=0)
    roots = ScalpRoots(roots.points.double(), roots.uv.double(), roots.rotations.double(), roots.face, roots.num_faces)
    dec = StrandDecoder(vae, roots)
    idx = torch.arange(3)
    Z = (torch.randn(vae.latent_dim, 4, 4, dtype=torch.float64) * 0.3).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda z: dec(z, idx)[0][:, ::20], (Z,), eps=1e-6, atol=1e-5)
    assert all(p.grad is None for p in vae.parameters())  # G stays frozen


def test_decoded_strands_are_rooted(head) -> None:
    from _fine_subject import tiny_vae

    roots = sample_scalp_roots(head, head.v_template, 500, seed=1)
    dec = StrandDecoder(tiny_vae(), roots)
    net = TextureUNet(80, width=8, levels=2, input_resolution=32, resolution=64)
    idx = even_root_indices(roots, 100, torch.Generator().manual_seed(0))
    s, z = dec(net()[:64], idx)
    assert s.shape == (len(idx), 100, 3) and z.shape == (len(idx), 64)
    np.testing.assert_allclose(s[:, 0].detach().numpy(), roots.points[idx].numpy(), atol=1e-6)


def test_sample_texture_reads_texel_centres() -> None:
    R = 8
    tex = torch.arange(R * R, dtype=torch.float32).reshape(1, R, R)
    i, j = 3, 5
    uv = torch.tensor([[(j + 0.5) / R, (i + 0.5) / R]])
    assert float(sample_texture(tex, uv)[0, 0]) == pytest.approx(i * R + j)


def test_even_root_indices_spread_over_faces() -> None:
    g = torch.Generator().manual_seed(0)
    face = torch.arange(10).repeat_interleave(20)  # 10 faces x 20 roots
    roots = ScalpRoots(torch.zeros(200, 3), torch.zeros(200, 2), torch.eye(3).expand(200, 3, 3), face, 10)
    idx = even_root_indices(roots, 35, g)
    counts = torch.bincount(roots.face[idx], minlength=10)
    assert len(idx) == 35 and len(set(idx.tolist())) == 35
    assert counts.min() == 3 and counts.max() == 4
    assert len(even_root_indices(roots, 5, g)) == 5  # fewer than the faces: random roots


def test_losses_known_answers() -> None:
    g = _sphere_grid(0.1)
    unit = 0.2
    z = torch.linspace(0, 0.05, 11)
    inside = torch.stack([torch.zeros_like(z), torch.zeros_like(z), z], -1)[None]  # along +z inside the sphere
    assert float(loss_vol(inside, g, unit)) == pytest.approx(0.0, abs=1e-12)
    out = inside + torch.tensor([0.0, 0.0, 0.13])  # points 2.. at 0.13 + z: outside by 0.03 + z
    exp = (((0.13 + z[1:]) - 0.1) / unit).pow(2).mean()
    assert float(loss_vol(out, g, unit)) == pytest.approx(float(exp), rel=0.05)
    # chamfer: surface points on the strand points -> 0; shifted by 1 cm -> (0.01 / unit)^2
    pts = inside[0, 1:]
    assert float(loss_chamfer(pts, inside, unit)) == pytest.approx(0.0, abs=1e-12)
    assert float(loss_chamfer(pts + torch.tensor([0.01, 0, 0]), inside, unit)) == pytest.approx((0.01 / unit) ** 2, rel=1e-4)
    # orientation: along beta = z -> 0; perpendicular -> 1; far from S -> no points
    surf = SurfaceIndex(inside[0].numpy())
    o, m = loss_orient(inside, g, surf, unit, threshold=0.001)
    assert m == 10 and float(o) == pytest.approx(0.0, abs=1e-6)
    across = torch.stack([z, torch.zeros_like(z), torch.zeros_like(z)], -1)[None]
    o, m = loss_orient(across, g, SurfaceIndex(across[0].numpy()), unit, 0.001)
    assert float(o) == pytest.approx(1.0, abs=1e-6)
    o, m = loss_orient(across + 1.0, g, SurfaceIndex(across[0].numpy()), unit, 0.001)
    assert m == 0 and float(o) == 0.0


def test_masked_l1_is_per_hair_pixel_summed_over_channels() -> None:
    from hairlib.fine.render_loss import masked_l1

    pred, target = torch.full((8, 8, 3), 0.75), torch.full((8, 8, 3), 0.25)
    small, big = torch.zeros(8, 8), torch.ones(8, 8)
    small[2:4, 2:4] = 1.0
    # 0.5 per channel, 3 channels: 1.5 whatever the mask's area (a mean over the image would give 1.5 x area share)
    assert float(masked_l1(pred, target, small)) == pytest.approx(1.5, rel=1e-5)
    assert float(masked_l1(pred, target, big)) == pytest.approx(1.5, rel=1e-5)
    pred2 = pred.clone()
    pred2[6:, 6:] = 5.0  # errors outside the mask do not count
    assert float(masked_l1(pred2, target, small)) == pytest.approx(1.5, rel=1e-5)
    with pytest.raises(ValueError, match="do not match"):
        masked_l1(pred, target, torch.ones(4, 4))


def test_methods_switch_losses() -> None:
    base = PROFILES["test"]
    geom = method_config(base, "geom")
    assert (geom.losses.vol, geom.losses.chm, geom.losses.orient) == (True, True, True)
    assert not (geom.losses.silhouette or geom.losses.rgb or geom.losses.prior)
    assert not method_config(base, "geom_no_chm").losses.chm
    assert not method_config(base, "geom_no_vol").losses.vol
    assert not method_config(base, "geom_no_orient").losses.orient
    assert method_config(base, "render_ns").render_mode == "hard"
    full = method_config(base, "fine")
    assert all(getattr(full.losses, k) for k in ("vol", "chm", "orient", "silhouette", "rgb", "prior"))
    assert not method_config(base, "fine_no_prior").losses.prior
    assert not method_config(base, "fine_no_rgb").losses.rgb
    assert set(METHODS) | {"prior_sample", "field_trace"} == set(ALL_METHODS)
    with pytest.raises(ValueError, match="unknown"):
        method_config(base, "nope")
    with pytest.raises(ValueError, match="texture_resolution"):
        dataclasses.replace(base, texture_resolution=60).validate()


def test_trim_inside_bust() -> None:
    from hairlib.fine.export import trim_inside_bust

    bust = _sphere_grid(0.1)
    x = torch.linspace(0.2, -0.05, 26)  # from outside into the sphere (surface at 0.1)
    s = torch.stack([x, torch.zeros_like(x), torch.zeros_like(x)], -1)[None].numpy()
    out = trim_inside_bust(np.concatenate([s, s[:, ::-1].copy()]), bust, 0.002)
    assert out.num_strands == 1  # the strand rooted inside is dropped
    assert float(bust.query(torch.as_tensor(out.points)).min()) >= -0.002


def test_trim_to_length_cuts_at_the_arc_length() -> None:
    from hairlib.fine.export import trim_to_length
    from hairlib.io.strands import strand_lengths
    from hairlib.io.strandset import StrandSet

    x = np.arange(11, dtype=np.float32) * 0.01  # 10 segments of 1 cm along x
    long = np.stack([x, np.zeros_like(x), np.zeros_like(x)], -1)
    short = long[:4].copy()  # 3 cm
    out, n_cut = trim_to_length(StrandSet.from_list([long, short]), 0.045)
    assert n_cut == 1
    np.testing.assert_allclose(strand_lengths(out), [0.045, 0.03], atol=1e-6)
    np.testing.assert_allclose(out.strand(0)[-1], [0.045, 0.0, 0.0], atol=1e-6)  # interpolated end point
    assert len(out.strand(0)) == 6 and np.array_equal(out.strand(1), short)
    again, n_again = trim_to_length(out, 0.045)  # idempotent: cut strands are not cut again
    assert n_again == 0 and np.array_equal(again.points, out.points)
    on_point, n = trim_to_length(StrandSet.from_list([long]), 0.05)  # the cut falls on a point: no extra point
    assert n == 1 and len(on_point.strand(0)) == 6
    with pytest.raises(ValueError, match="max_length"):
        trim_to_length(StrandSet.from_list([long]), 0.0)


def _toy_inputs(head, cfg: FineConfig, bad: bool = False):
    from hairlib.fine.trainer import FineInputs
    from hairlib.prior.textures import scalp_grid_full

    v = head.v_template
    c = v.mean(0)
    g = _sphere_grid(0.16, n=33, half=0.25, beta=(0.0, -1.0, 0.0))
    g = SDFGrid(g.sdf, g.bbox_min + torch.as_tensor(c, dtype=torch.float32), g.bbox_max + torch.as_tensor(c, dtype=torch.float32),
                g.orientation)
    if bad:
        g = SDFGrid(torch.full_like(g.sdf, float("nan")), g.bbox_min, g.bbox_max, g.orientation)
    surf = torch.as_tensor(c + 0.15 * np.random.default_rng(0).normal(size=(300, 3)), dtype=torch.float32)
    roots = sample_scalp_roots(head, v, cfg.num_roots, seed=0)
    mask = torch.as_tensor(scalp_grid_full(head, v, cfg.texture_resolution).mask)
    return FineInputs(g, surf, roots, mask, 0.2, max_length=0.3)


def _geom_cfg(**kw) -> FineConfig:
    cfg = method_config(PROFILES["test"], "geom")
    return dataclasses.replace(cfg, **{"iterations": 20, "checkpoint_every": 5, "log_every": 5, "num_roots": 2000,
                                       "strands_per_iter": 64, "chamfer_points": 200, **kw})


def test_loss_code_known_answer_and_validation() -> None:
    z = torch.tensor([[3.0, 4.0], [0.0, 0.0]], requires_grad=True)
    L = loss_code(z)
    assert float(L.detach()) == pytest.approx((9 + 16) / 4)
    L.backward()
    torch.testing.assert_close(z.grad, z.detach() / 2)  # d/dz of sum z^2 / 4
    with pytest.raises(ValueError, match="L_code"):
        loss_code(torch.zeros(0, 4))


def test_w_code_adds_the_term_and_shrinks_the_codes(head, tmp_path) -> None:
    import csv

    from _fine_subject import tiny_vae

    from hairlib.fine.trainer import train_fine

    torch.set_num_threads(1)
    norms = {}
    for w in (0.0, 10.0):
        base = _geom_cfg(lr=3e-3)
        cfg = dataclasses.replace(base, losses=dataclasses.replace(base.losses, w_code=w))
        inputs = _toy_inputs(head, cfg)
        model, _ = train_fine(inputs, StrandDecoder(tiny_vae(), inputs.roots), cfg, tmp_path / f"w{w}")
        header = next(csv.reader(open(tmp_path / f"w{w}" / "curves.csv")))
        assert ("code" in header) == (w > 0)
        with torch.no_grad():
            norms[w] = float(model.textures()[0].pow(2).mean())
    assert norms[10.0] < norms[0.0]


def test_code_init_sets_the_starting_codes(head, tmp_path) -> None:
    from _fine_subject import tiny_vae

    from hairlib.fine.trainer import train_fine

    torch.set_num_threads(1)
    cfg = _geom_cfg(lr=1e-12, iterations=1, checkpoint_every=1)
    inputs = _toy_inputs(head, cfg)
    c = torch.linspace(-0.5, 0.5, cfg.geometry_channels)
    inputs.code_init = c
    model, _ = train_fine(inputs, StrandDecoder(tiny_vae(), inputs.roots), cfg, tmp_path / "init")
    with torch.no_grad():
        Z = model.textures()[0]
    torch.testing.assert_close(Z.mean(dim=(1, 2)), c, atol=5e-3, rtol=0)
    inputs.code_init = torch.zeros(3)
    with pytest.raises(ValueError, match="code_init"):
        train_fine(inputs, StrandDecoder(tiny_vae(), inputs.roots), cfg, tmp_path / "bad")


def test_training_lowers_the_geometry_loss_and_resumes(head, tmp_path) -> None:
    from _fine_subject import tiny_vae

    from hairlib.fine.trainer import train_fine

    torch.set_num_threads(1)
    cfg = _geom_cfg(lr=3e-3)
    inputs = _toy_inputs(head, cfg)
    dec = StrandDecoder(tiny_vae(), inputs.roots)
    model, summary = train_fine(inputs, dec, cfg, tmp_path / "full")
    import csv

    rows = list(csv.DictReader(open(tmp_path / "full" / "curves.csv")))
    chm = [float(r["chm"]) for r in rows]
    assert chm[-1] < chm[0]
    # killed after 10 steps, then resumed: the same weights as the uninterrupted run
    train_fine(inputs, StrandDecoder(tiny_vae(), inputs.roots), cfg, tmp_path / "cut", stop_after=10)
    # asked to stop at a step it has already reached, a resumed run takes no step
    at10, s10 = train_fine(inputs, StrandDecoder(tiny_vae(), inputs.roots), cfg, tmp_path / "cut", stop_after=10)
    assert s10["steps"] == 10 and s10["resumed_from"] == 10
    resumed, s2 = train_fine(inputs, StrandDecoder(tiny_vae(), inputs.roots), cfg, tmp_path / "cut")
    assert s2["resumed_from"] == 10
    for a, b in zip(model.state_dict().values(), resumed.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


def test_nan_stops_naming_step_and_terms(head, tmp_path) -> None:
    from _fine_subject import tiny_vae

    from hairlib.fine.trainer import train_fine
    from hairlib.prior.training import TrainingDiverged

    cfg = _geom_cfg(iterations=3)
    inputs = _toy_inputs(head, cfg, bad=True)
    with pytest.raises(TrainingDiverged, match=r"step 1.*vol=nan.*chm=.*orient="):
        train_fine(inputs, StrandDecoder(tiny_vae(), inputs.roots), cfg, tmp_path / "nan")
