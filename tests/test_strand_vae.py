"""Strand VAE: shapes, p_1 = 0, loss terms, curvature formula, tiny training, datasets."""

from __future__ import annotations

import struct

import numpy as np
import pandas as pd
import pytest
import torch

from dataclasses import asdict, replace

from hairlib.prior.config import VAE_PROFILES
from hairlib.prior.train_vae import evaluate_strand_vae, train_strand_vae
from hairlib.prior.vae import StrandVAE, curvatures, data_terms, encode_strands, load_strand_vae

TINY = asdict(VAE_PROFILES["test"].model)


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """One torch thread: on a loaded 2-core machine two spinning threads are ~10x slower."""
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


def _helix(n: int, l: int = 100, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, l)[None, :]
    r, f, length = rng.uniform(0.002, 0.006, (n, 1)), rng.uniform(3, 8, (n, 1)), rng.uniform(0.1, 0.3, (n, 1))
    pts = np.stack([r * np.cos(2 * np.pi * f * s) - r, r * np.sin(2 * np.pi * f * s), length * s], -1)
    return pts.astype(np.float32)


def test_shapes_root_and_validation():
    torch.manual_seed(0)
    vae = StrandVAE(TINY).eval()
    x = torch.from_numpy(_helix(5))
    mu, ls = vae.encode(x)
    assert mu.shape == (5, 64) and ls.shape == (5, 64)
    y = vae.decode(mu)
    assert y.shape == (5, 100, 3) and torch.all(y[:, 0] == 0)
    rec, mu2, _ = vae(x)
    assert rec.shape == (5, 100, 3) and torch.allclose(mu, mu2)
    assert torch.allclose(vae.encode(x[:1])[0], mu[:1], atol=1e-5)  # eval-mode BatchNorm: batch-independent codes
    vae.train()
    assert torch.allclose(torch.from_numpy(encode_strands(vae, x[:1].numpy())), mu[:1], atol=1e-5)
    assert vae.training  # encode_strands restores the mode
    with pytest.raises(ValueError, match="vae.py.*\\(B, 100, 3\\)"):
        vae.encode(torch.zeros(2, 50, 3))
    with pytest.raises(ValueError, match="unknown model config"):
        StrandVAE({"bogus": 1})


def test_curvature_of_regular_polygon_and_loss_terms():
    theta = 0.3  # turning angle of a regular polygon: g = ||b_l x b_l+1|| = sin(theta) (= 2 sin(theta/2) cos(theta/2))
    k = np.arange(100)
    pts = np.stack([np.cos(k * theta), np.sin(k * theta), np.zeros(100)], 1)[None]
    g = curvatures(torch.from_numpy(pts))
    assert g.shape == (1, 98) and torch.allclose(g, torch.full_like(g, np.sin(theta)), atol=1e-6)
    # chord direction turns by theta: |b_l - b_l+1| = 2 sin(theta / 2)
    b = np.diff(pts[0], axis=0)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    assert np.allclose(np.linalg.norm(b[1:] - b[:-1], axis=1), 2 * np.sin(theta / 2))
    line = torch.from_numpy(np.stack([np.zeros(100), np.zeros(100), np.linspace(0, 1, 100)], 1)[None])
    assert curvatures(line).abs().max() < 1e-5
    x = torch.from_numpy(_helix(4)).double()
    same = data_terms(x, x)
    assert all(float(v.abs().max()) < 1e-3 for v in same.values())
    other = data_terms(x, x.flip(0))
    assert all(float(v.min()) > 0 for v in other.values())


def test_loss_zero_for_identical_positive_otherwise_and_tiny_training_lowers_it():
    torch.manual_seed(0)
    vae = StrandVAE(TINY)
    x = torch.from_numpy(_helix(32))
    opt = torch.optim.Adam(vae.parameters(), lr=3e-3)
    first = vae.loss(x)
    assert all(first[k].item() > 0 for k in ("pos", "dir", "curv", "kl", "total"))
    losses = []
    for _ in range(40):
        terms = vae.loss(x)
        opt.zero_grad()
        terms["total"].backward()
        opt.step()
        losses.append(terms["pos"].item())
    assert np.mean(losses[-5:]) < 0.5 * np.mean(losses[:5])


def _write_usc(path, strands: list[np.ndarray]) -> None:
    parts = [struct.pack("<i", len(strands))]
    for s in strands:
        parts += [struct.pack("<i", len(s)), s.astype("<f4").tobytes()]
    path.write_bytes(b"".join(parts))


def test_usc_dataset_train_eval_load(tmp_path):
    from hairlib.head.template import template_head
    from hairlib.prior.alignment import scalp_frames
    from hairlib.prior.dataset import build_strand_dataset, load_strand_dataset

    head = template_head()
    fr = scalp_frames(head)
    rng = np.random.default_rng(1)
    usc = tmp_path / "usc"
    usc.mkdir()
    for h in range(3):
        rows = rng.choice(len(fr.face_ids), 30, replace=False)
        strands = [fr.centroids[r] + fr.normals[r] * 1e-4 + np.linspace(0, 0.15, 20)[:, None] * [0.1, -1, 0.2]
                   for r in rows]
        strands.append(fr.centroids[rows[0]][None])  # a bare scalp sample (1 point): dropped
        _write_usc(usc / f"strands{h:05d}.data", strands)
    out = build_strand_dataset(tmp_path / "ds.npz", num_hairstyles=0, strands_per_hairstyle=25, seed=0, usc_dir=usc)
    data = load_strand_dataset(out)
    assert data["strands"].shape == (75, 100, 3) and np.all(data["strands"][:, 0] == 0)
    assert set(data["style_names"][data["style"]]) == {"usc"} and list(data["hs_parting"])[0] == "strands00000.data"
    assert np.allclose(np.linalg.norm(data["strands"][:, -1], axis=1), 0.15 * np.linalg.norm([0.1, -1, 0.2]), rtol=1e-4)
    with pytest.raises(ValueError, match="no .data files"):
        (tmp_path / "empty").mkdir()
        build_strand_dataset(tmp_path / "x.npz", num_hairstyles=1, strands_per_hairstyle=5, seed=0, usc_dir=tmp_path / "empty")

    path = train_strand_vae(out, tmp_path / "run", profile="test", device="cpu", seed=0,
                            overrides={"steps": 40, "ckpt_every": 20})
    assert (tmp_path / "run" / "checkpoints" / "vae" / "ckpt_step40.pt").is_file()
    assert (tmp_path / "run" / "curves" / "vae.png").is_file()
    assert (tmp_path / "run" / "config.json").is_file()
    csv = pd.read_csv(tmp_path / "run" / "curves" / "vae.csv")
    assert {"step", "total", "pos", "dir", "curv", "kl", "lr", "time_s"} <= set(csv.columns)
    # training lowered the loss: the data terms of the last logged steps against the first ones
    first, last = csv.iloc[:3], csv.iloc[-3:]
    assert last["pos"].mean() < 0.7 * first["pos"].mean(), (first["pos"].tolist(), last["pos"].tolist())
    assert last["total"].mean() < first["total"].mean()
    rep = pd.read_csv(tmp_path / "run" / "reports" / "vae_eval.csv")
    assert list(rep["style"]) == ["usc", "all"] and rep["point_mean_mm"].iloc[0] > 0
    vae = load_strand_vae(path, "cpu")
    assert not vae.training
    z = encode_strands(vae, data["strands"][:10], batch=4)
    assert z.shape == (10, 64) and z.dtype == np.float32
    df = evaluate_strand_vae(vae, data["strands"][:10], np.array(["usc"] * 10))
    assert df.loc[df["style"] == "all", "point_p95_mm"].item() >= df.loc[df["style"] == "all", "point_mean_mm"].item()
    # a resumed run with a different config is refused, naming the differing key
    with pytest.raises(ValueError, match="lambda_c"):
        train_strand_vae(out, tmp_path / "run", profile="test", device="cpu", with_curvature=False,
                         overrides={"steps": 40, "ckpt_every": 20})


def test_procedural_dataset_small(tmp_path):
    from hairlib.prior.dataset import build_strand_dataset, load_strand_dataset

    out = build_strand_dataset(tmp_path / "p.npz", num_hairstyles=3, strands_per_hairstyle=10, seed=2)
    data = load_strand_dataset(out)
    assert data["strands"].shape == (30, 100, 3) and data["strands"].dtype == np.float32
    assert list(data["hs_style"]) == ["straight", "straight", "straight"]  # cycles lengths first
    assert list(data["hs_length"]) == ["short", "medium", "long"] and np.all(data["hs_seed"] >= 10_000)
    assert np.all(data["strands"][:, 0] == 0)
    # strands leave the scalp outwards: the local normal coordinate grows from the root
    assert np.median(data["strands"][:, 3, 2]) > 0


def test_lr_schedule_warmup_then_cosine():
    from hairlib.prior.train_vae import _lr_factor

    f = _lr_factor(100, 10, 2e-3, 1e-5)
    lrs = np.array([2e-3 * f(t) for t in range(101)])
    assert lrs[0] == pytest.approx(2e-4, rel=1e-3)  # (t + 1) / warmup of the cosine value at t = 0
    assert np.all(np.diff(lrs[:10]) > 0)  # rising during the warm-up
    assert lrs[9] == pytest.approx(1e-5 + (2e-3 - 1e-5) * 0.5 * (1 + np.cos(np.pi * 9 / 100)), rel=1e-6)
    assert np.all(np.diff(lrs[10:]) < 0) and lrs[100] == pytest.approx(1e-5, rel=1e-6)
    g = _lr_factor(100, 0, 2e-3, 1e-5)  # no warm-up: plain cosine annealing from lr
    assert g(0) == pytest.approx(1.0) and 2e-3 * g(50) == pytest.approx(0.5 * (2e-3 + 1e-5), rel=1e-6)
    h = _lr_factor(100, 0, 2e-3, 1e-5, decay_frac=0.4)  # held for 60 steps, then cosine to lr_min
    assert h(0) == h(60) == pytest.approx(1.0) and 2e-3 * h(80) == pytest.approx(0.5 * (2e-3 + 1e-5), rel=1e-6)
    assert 2e-3 * h(100) == pytest.approx(1e-5, rel=1e-6)



def test_decoder_matches_siren_formula_per_strand():
    """G's batched forward (layer 1 shared by the batch) equals the modulated SIREN written out per strand."""
    from hairlib.prior.vae import ModulatedSiren

    torch.manual_seed(0)
    for w_hidden in (1.0, 2.0):  # w_k = 1 skips the multiply; other w_k multiply
        g = ModulatedSiren(latent_dim=8, num_layers=3, width=16, num_offsets=9, w0=30.0, w0_hidden=w_hidden)
        z = torch.randn(4, 8)
        out = g(z)
        assert out.shape == (4, 9, 3)
        for i in range(4):
            x = torch.linspace(0.0, 1.0, 10)[:-1, None]  # x_l = l / (L - 1), l = 0 .. L - 2
            y, a = x, z[i:i + 1]
            for k in range(3):
                a = torch.relu(g.mod[k](a if k == 0 else torch.cat([a, z[i:i + 1]], 1)))
                y = a * torch.sin(g.w[k] * (y @ g.synth[k].weight.T + g.synth[k].bias))
            ref = y @ g.out.weight.T + g.out.bias
            assert torch.allclose(out[i], ref, atol=1e-6), (w_hidden, i)


def test_compiled_loss_matches_eager():
    """Profile key ``compile`` (preview) changes speed only: same loss terms and gradients as eager."""
    from hairlib.prior.train_vae import make_loss

    torch.manual_seed(0)
    vae = StrandVAE(TINY).eval()  # eval: z = z_mu, no sampling noise to compare
    x = torch.from_numpy(_helix(16, seed=3))
    res = {}
    for flag in (False, True):
        vae.zero_grad(set_to_none=True)
        terms = make_loss(vae, replace(VAE_PROFILES["test"], compile=flag))(x)
        terms["total"].backward()
        res[flag] = ({k: v.item() for k, v in terms.items()}, [p.grad.clone() for p in vae.parameters()])
    for k, v in res[False][0].items():
        assert res[True][0][k] == pytest.approx(v, rel=1e-4, abs=1e-7), k
    for ge, gc in zip(res[False][1], res[True][1]):
        assert torch.allclose(ge, gc, rtol=1e-3, atol=1e-6)
