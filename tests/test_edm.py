"""EDM preconditioning, loss, Heun sampler, prior_loss, LR schedule and a tiny training run."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from hairlib.prior.edm import EDMLoss, EDMPrecond, edm_coefficients, estimate_sigma_data, loss_weight, prior_loss
from hairlib.prior.sampler import edm_sampler, sigma_steps
from hairlib.prior.train_diffusion import InverseLR, inverse_lr_factor, load_diffusion, train_diffusion_prior
from hairlib.prior.unet import UNet

torch.set_num_threads(1)  # 2 threads spin badly on the shared 2-core machine
TINY = dict(model_channels=8, channel_mult=(1, 2), num_blocks=1, attn_resolutions=(16,), dropout=0.0)


class Recorder(torch.nn.Module):
    """F that records its inputs and returns a constant 3."""

    def forward(self, x, c_noise):
        self.x, self.c_noise = x.clone(), c_noise.clone()
        return torch.full_like(x, 3.0)


def test_preconditioning_constants_by_hand():
    c_skip, c_out, c_in, c_noise = (float(c) for c in edm_coefficients(torch.tensor(1.0), 0.5))
    assert c_skip == pytest.approx(0.25 / 1.25) and c_out == pytest.approx(0.5 / math.sqrt(1.25))
    assert c_in == pytest.approx(1 / math.sqrt(1.25)) and c_noise == pytest.approx(0.0, abs=1e-12)
    rec = Recorder()
    D = EDMPrecond(rec, sigma_data=0.5)
    x = torch.randn(2, 4, 8, 8)
    out = D(x, torch.tensor([2.0, 0.1]))
    assert rec.c_noise.tolist() == pytest.approx([math.log(2) / 4, math.log(0.1) / 4], rel=1e-6)
    assert torch.allclose(rec.x[0], x[0] / math.sqrt(4.25), atol=1e-6)
    expect0 = 0.25 / 4.25 * x[0] + 2 * 0.5 / math.sqrt(4.25) * 3.0
    assert torch.allclose(out[0], expect0, atol=1e-5)
    with pytest.raises(ValueError, match="sigma has 3 values"):
        D(x, torch.ones(3))


def test_denoiser_is_identity_at_tiny_sigma_for_any_F():
    torch.manual_seed(0)
    net = UNet(in_channels=4, resolution=16, **TINY)
    for p in net.parameters():  # random weights everywhere so F is far from zero
        p.data.normal_(0, 0.3)
    D = EDMPrecond(net, sigma_data=0.7)
    x = torch.randn(3, 4, 16, 16)
    with torch.no_grad():
        f = net(x, torch.zeros(3))
        out = D(x, 1e-6)
    assert f.abs().mean() > 0.1
    assert (out - x).abs().max() < 1e-4 * max(1.0, float(f.abs().max()))


def test_loss_weight_and_masked_loss():
    sd = 0.8
    for s in (0.01, 0.5, 3.0):
        c_out = float(edm_coefficients(torch.tensor(s), sd)[1])
        assert float(loss_weight(s, sd)) == pytest.approx((s * s + sd * sd) / (s * sd) ** 2, rel=1e-9)
        assert float(loss_weight(s, sd)) == pytest.approx(1 / c_out**2, rel=1e-6)
    y = torch.randn(2, 3, 4, 4)
    mask = torch.zeros(4, 4, dtype=torch.bool)
    mask[:2] = True
    noise = torch.randn_like(y)
    D0 = lambda x, s: torch.zeros_like(x)  # noqa: E731
    loss = EDMLoss(sd)
    got, _ = loss.per_sample(D0, y, mask, torch.tensor(0.5), noise)
    expect = loss_weight(0.5, sd) * (y[:, :, :2] ** 2).mean(dim=(1, 2, 3))
    assert torch.allclose(got, expect, rtol=1e-5)
    junk = lambda x, s: torch.where(mask, torch.zeros_like(x), 1e6 * torch.ones_like(x))  # noqa: E731
    assert torch.allclose(loss.per_sample(junk, y, mask, torch.tensor(0.5), noise)[0], got)
    g = torch.Generator().manual_seed(0)
    sig = loss.sample_sigma(20000, "cpu", g).log()
    assert float(sig.mean()) == pytest.approx(-1.2, abs=0.03) and float(sig.std()) == pytest.approx(1.2, abs=0.03)
    assert estimate_sigma_data(np.full(10, 2.0) + np.arange(10) % 2) == pytest.approx(0.5)


def test_heun_sampler_on_gaussian_data():
    sd = 0.5
    D = lambda x, s: x * sd**2 / (sd**2 + s.reshape(-1, 1, 1, 1) ** 2)  # noqa: E731 - optimal denoiser
    t = sigma_steps(18)
    assert float(t[0]) == pytest.approx(80.0) and float(t[-2]) == pytest.approx(0.002) and float(t[-1]) == 0
    assert torch.all(t[1:] < t[:-1])
    for steps, churn in ((18, 0.0), (64, 10.0)):  # stochastic Heun needs more steps for the same error
        x = edm_sampler(D, (4000, 1, 2, 2), num_steps=steps, S_churn=churn, generator=torch.Generator().manual_seed(1))
        assert float(x.std()) == pytest.approx(sd, rel=0.1), churn
        assert abs(float(x.mean())) < 0.05


def test_prior_loss_gradients_reach_Z_only():
    torch.manual_seed(0)
    net = UNet(in_channels=4, resolution=32, **TINY)
    for p in net.parameters():
        p.data.normal_(0, 0.1)
    D = EDMPrecond(net, 0.5)
    before = {k: v.clone() for k, v in D.state_dict().items()}
    Z = torch.randn(4, 256, 256, requires_grad=True)
    mask = torch.zeros(256, 256, dtype=torch.bool)
    mask[64:192, 64:192] = True
    loss = prior_loss(D, Z, mask, generator=torch.Generator().manual_seed(3), num_samples=2)
    loss.backward()
    assert loss.item() > 0 and Z.grad is not None and Z.grad.abs().sum() > 0
    assert all(p.grad is None for p in D.parameters()) and all(p.requires_grad for p in D.parameters())
    assert all(torch.equal(before[k], v) for k, v in D.state_dict().items())
    assert float(Z.grad[:, ~mask].abs().max()) == 0.0  # off-scalp texels get no gradient
    assert D.training  # mode restored
    with pytest.raises(ValueError, match="divisible by 8"):
        prior_loss(D, torch.zeros(4, 100, 100), torch.ones(100, 100, dtype=torch.bool))
    # with a latent scale s, prior_loss(Z) is the loss of the unscaled denoiser on Z / s
    D_s = EDMPrecond(net, 0.5, latent_scale=2.5)
    with torch.no_grad():
        a = prior_loss(D_s, Z, mask, generator=torch.Generator().manual_seed(3), num_samples=2)
        b = prior_loss(D, Z / 2.5, mask, generator=torch.Generator().manual_seed(3), num_samples=2)
    assert float(a) == pytest.approx(float(b), rel=1e-5)
    assert torch.allclose(D_s.from_diffusion(D_s.to_diffusion(Z)), Z)
    with pytest.raises(ValueError, match="latent_scale"):
        EDMPrecond(net, 0.5, latent_scale=0.0)


def test_inverse_lr_schedule_values():
    assert inverse_lr_factor(0) == pytest.approx(0.01)
    assert inverse_lr_factor(99) == pytest.approx((1 - 0.99**100) / (1 + 99 / 20000))
    assert inverse_lr_factor(20000 - 1, warmup=0.0) == pytest.approx(1 / (1 + 19999 / 20000))
    p = torch.nn.Parameter(torch.zeros(1))
    opt = torch.optim.AdamW([p], lr=1e-4)
    sch = InverseLR(opt)
    lrs = []
    for _ in range(5):
        lrs.append(opt.param_groups[0]["lr"])
        opt.step()
        sch.step()
    assert lrs == pytest.approx([1e-4 * inverse_lr_factor(s) for s in range(5)])


def _smooth_dataset(path, num_textures: int = 4, channels: int = 64, seed: int = 0):
    """Textures whose 8 x 8 texel blocks share one code (every Z_LR of a texture is the same 32 x 32
    field): a pattern common to all textures plus a smaller smooth per-texture part."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:32, 0:32] / 32.0
    mask = ((np.mgrid[0:256, 0:256] - 127.5) ** 2).sum(0) < 110**2
    latents, index = [], []
    common = rng.uniform(-1.5, 1.5, channels) * np.cos(2 * np.pi * xx[..., None])  # shared by every texture
    for t in range(num_textures):
        f, g, ph = rng.uniform(0.5, 2, channels), rng.uniform(0.5, 2, channels), rng.uniform(0, 6.3, channels)
        field = common + 0.3 * np.sin(2 * np.pi * (f * xx[..., None] + g * yy[..., None]) + ph)  # (32, 32, C)
        latents.append(field.reshape(-1, channels))
        idx = np.repeat(np.repeat(np.arange(1024).reshape(32, 32), 8, 0), 8, 1) + 1024 * t
        index.append(np.where(mask, idx, -1))
    np.savez(path, latents=np.concatenate(latents).astype(np.float32), index=np.stack(index).astype(np.int32),
             mask=mask, hairstyle_id=np.arange(num_textures), augmented=np.zeros(num_textures, bool))
    return path


def test_tiny_training_lowers_loss_and_resumes_exactly(tmp_path):
    from hairlib.prior.textures import TextureDataset

    npz = _smooth_dataset(tmp_path / "tex.npz", channels=8)
    over = {"unet": TINY, "steps": 60, "batch_size": 8, "checkpoint_every": 20, "ema_decay": 0.8, "latent_scale": "none"}
    ds = TextureDataset(npz)
    g = torch.Generator().manual_seed(7)
    y, m = ds.batch(np.array([0, 1, 2, 3] * 2), np.array([[0, 0], [3, 5], [7, 7], [1, 2]] * 2))
    sig, noise = torch.tensor([0.05, 0.2, 0.5, 1.0, 0.1, 0.3, 0.8, 2.0]), torch.randn(y.shape, generator=g)
    path = train_diffusion_prior(npz, None, tmp_path / "a", profile="test", device="cpu", overrides=over, evaluate=False, num_threads=1)
    model = load_diffusion(path)
    assert model.latent_scale == 1.0  # latent_scale "none": the raw codes
    loss = EDMLoss(model.sigma_data)
    base = lambda x, s: edm_coefficients(s, model.sigma_data)[0].reshape(-1, 1, 1, 1) * x  # noqa: E731 - F = 0 at init
    with torch.no_grad():
        l0 = float(loss.per_sample(base, y, m, sig, noise)[0].mean())
        l1 = float(loss.per_sample(model, y, m, sig, noise)[0].mean())
    assert l1 < 0.8 * l0, (l0, l1)  # beats the F = 0 (Wiener-filter) start
    assert (tmp_path / "a" / "curves" / "diffusion.csv").is_file() and (tmp_path / "a" / "curves" / "diffusion.png").is_file()
    # interrupted at step 40, resumed: same final weights as the uninterrupted run
    train_diffusion_prior(npz, None, tmp_path / "b", profile="test", device="cpu", overrides=over, evaluate=False,
                          max_steps=40, num_threads=1)
    assert not (tmp_path / "b" / "diffusion.pt").exists()
    path_b = train_diffusion_prior(npz, None, tmp_path / "b", profile="test", device="cpu", overrides=over, evaluate=False, num_threads=1)
    sa, sb = torch.load(path, weights_only=False)["model"], torch.load(path_b, weights_only=False)["model"]
    assert all(torch.allclose(sa[k], sb[k], atol=1e-6) for k in sa)
    with pytest.raises(ValueError, match="unknown profile"):
        train_diffusion_prior(npz, None, tmp_path / "c", profile="huge", device="cpu", evaluate=False, num_threads=1)
    # latent_scale "unit" (the default): codes divided by their on-scalp std, so sd ~ 1
    path_u = train_diffusion_prior(npz, None, tmp_path / "u", profile="test", device="cpu", evaluate=False,
                                   num_threads=1, overrides={**over, "steps": 2, "latent_scale": "unit"})
    unit = load_diffusion(path_u)
    assert unit.latent_scale == pytest.approx(float(ds.on_scalp_latents().std()), rel=0.05)
    assert unit.latent_scale != pytest.approx(1.0, abs=0.05)
    assert unit.sigma_data == pytest.approx(1.0, rel=0.05)
    with pytest.raises(ValueError, match="latent_scale"):
        train_diffusion_prior(npz, None, tmp_path / "v", profile="test", device="cpu", evaluate=False,
                              num_threads=1, overrides={**over, "latent_scale": "per-channel"})
