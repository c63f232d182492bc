"""EDM preconditioning and training loss (Karras et al. 2022), and the Stage-II prior loss.

Paper (Neural Haircut, Sec. 3.2 and supplement "Hairstyle diffusion model"): a training
sample y = Z_LR (64, 32, 32) is noised, x = y + sigma * eps, and denoised by

    D(x, sigma) = c_skip(sigma) x + c_out(sigma) F(c_in(sigma) x, c_noise(sigma)),
    c_skip = sd^2 / (sigma^2 + sd^2),  c_out = sigma sd / sqrt(sigma^2 + sd^2),
    c_in = 1 / sqrt(sigma^2 + sd^2),   c_noise = ln(sigma) / 4,

with sd = sigma_data. L_diff = E[lambda(sigma) ||D(x, sigma) - y||^2], ln sigma ~ N(P_mean,
P_std^2), lambda(sigma) = (sigma^2 + sd^2) / (sigma sd)^2. Off-scalp texels are masked out of
the loss.

Latent scale (as Latent Diffusion's ``scale_factor``): the diffusion works on y = Z / s, the
VAE codes divided by one scalar s (by default the standard deviation of the on-scalp training
latents, so that y has unit variance and sd ~ 1). Noise levels sigma are in these scaled
units; :attr:`EDMPrecond.latent_scale` holds s, and :func:`prior_loss` and the sampler divide
and multiply by it, so callers pass and get VAE codes.
"""

from __future__ import annotations

import math
from contextlib import contextmanager

import numpy as np
import torch
from torch import nn


def edm_coefficients(sigma: torch.Tensor | float, sigma_data: float) -> tuple:
    """(c_skip, c_out, c_in, c_noise) for noise level(s) ``sigma`` (> 0), same shape as sigma."""
    sigma = torch.as_tensor(sigma, dtype=torch.float64 if not torch.is_tensor(sigma) else None)
    sd2 = sigma_data * sigma_data
    c_skip = sd2 / (sigma**2 + sd2)
    c_out = sigma * sigma_data / (sigma**2 + sd2).sqrt()
    c_in = 1.0 / (sigma**2 + sd2).sqrt()
    c_noise = sigma.log() / 4.0
    return c_skip, c_out, c_in, c_noise


def randn(shape, generator: torch.Generator | None, device, dtype=torch.float32) -> torch.Tensor:
    """Standard normal samples drawn on the generator's device, returned on ``device``."""
    gdev = generator.device if generator is not None else device
    return torch.randn(tuple(shape), generator=generator, device=gdev, dtype=dtype).to(device)


def loss_weight(sigma: torch.Tensor | float, sigma_data: float) -> torch.Tensor:
    """lambda(sigma) = (sigma^2 + sd^2) / (sigma sd)^2 = 1 / c_out^2 (float64 for Python floats)."""
    sigma = sigma if torch.is_tensor(sigma) else torch.tensor(float(sigma), dtype=torch.float64)
    return (sigma**2 + sigma_data**2) / (sigma * sigma_data) ** 2


def estimate_sigma_data(latents: np.ndarray | torch.Tensor) -> float:
    """sigma_data: the standard deviation of on-scalp latent values (any shape, all entries)."""
    arr = np.asarray(latents.detach().cpu() if torch.is_tensor(latents) else latents, dtype=np.float64)
    if arr.size < 2 or not np.isfinite(arr).all():
        raise ValueError(f"hairlib.prior.edm: estimate_sigma_data needs >= 2 finite values, got {arr.size}")
    sd = float(arr.std())
    if sd <= 0:
        raise ValueError("hairlib.prior.edm: on-scalp latents have zero spread; sigma_data must be > 0")
    return sd


class EDMPrecond(nn.Module):
    """The preconditioned denoiser D(x, sigma) around a raw network F(x_in, c_noise).

    Args:
        net: F, called as ``net(x (B, C, H, W), c_noise (B,)) -> (B, C, H, W)``.
        sigma_data: sd, stored as a buffer (saved in state_dict).
    """

    def __init__(self, net: nn.Module, sigma_data: float, latent_scale: float = 1.0) -> None:
        super().__init__()
        if not (sigma_data > 0 and math.isfinite(sigma_data)):
            raise ValueError(f"hairlib.prior.edm: sigma_data must be finite and > 0, got {sigma_data}")
        if not (latent_scale > 0 and math.isfinite(latent_scale)):
            raise ValueError(f"hairlib.prior.edm: latent_scale must be finite and > 0, got {latent_scale}")
        self.net = net
        self.register_buffer("sigma_data_buf", torch.tensor(float(sigma_data), dtype=torch.float32))
        self.latent_scale = float(latent_scale)

    @property
    def sigma_data(self) -> float:
        return float(self.sigma_data_buf)

    def to_diffusion(self, Z: torch.Tensor) -> torch.Tensor:
        """VAE codes -> the diffusion's scaled space, Z / s."""
        return Z / self.latent_scale

    def from_diffusion(self, y: torch.Tensor) -> torch.Tensor:
        """The diffusion's scaled space -> VAE codes, y s."""
        return y * self.latent_scale

    def forward(self, x: torch.Tensor, sigma: torch.Tensor | float) -> torch.Tensor:
        """D(x, sigma): x (B, C, H, W) scaled codes (:meth:`to_diffusion`); sigma a scalar or (B,) noise std, same units."""
        if x.ndim != 4:
            raise ValueError(f"hairlib.prior.edm: EDMPrecond expects x (B, C, H, W), got {tuple(x.shape)}")
        sigma = torch.as_tensor(sigma, dtype=torch.float32, device=x.device).reshape(-1)
        if sigma.numel() == 1:
            sigma = sigma.expand(x.shape[0])
        if sigma.numel() != x.shape[0]:
            raise ValueError(f"hairlib.prior.edm: sigma has {sigma.numel()} values for a batch of {x.shape[0]}")
        c_skip, c_out, c_in, c_noise = edm_coefficients(sigma, self.sigma_data)
        b = (-1, 1, 1, 1)
        f = self.net(c_in.reshape(b) * x, c_noise)
        return c_skip.reshape(b) * x + c_out.reshape(b) * f


def _mask_tensor(mask, shape: torch.Size, device) -> torch.Tensor:
    """Broadcastable (B|1, 1, H, W) float mask from (H, W), (B, H, W) or (B, 1, H, W)."""
    if mask is None:
        return torch.ones((1, 1, *shape[-2:]), device=device)
    m = torch.as_tensor(mask, device=device).float()
    if m.ndim == 2:
        m = m[None, None]
    elif m.ndim == 3:
        m = m[:, None]
    if m.shape[-2:] != shape[-2:]:
        raise ValueError(f"hairlib.prior.edm: mask {tuple(m.shape)} does not match textures {tuple(shape)}")
    return m


class EDMLoss:
    """L_diff with ln sigma ~ N(P_mean, P_std^2) and lambda(sigma), over on-scalp texels only."""

    def __init__(self, sigma_data: float, P_mean: float = -1.2, P_std: float = 1.2) -> None:
        if not sigma_data > 0:
            raise ValueError(f"hairlib.prior.edm: sigma_data must be > 0, got {sigma_data}")
        self.sigma_data, self.P_mean, self.P_std = float(sigma_data), float(P_mean), float(P_std)

    def sample_sigma(self, n: int, device, generator: torch.Generator | None = None) -> torch.Tensor:
        """(n,) noise levels, ln sigma ~ N(P_mean, P_std^2)."""
        z = randn((n,), generator, device)
        return (z * self.P_std + self.P_mean).exp()

    def per_sample(self, D, y: torch.Tensor, mask=None, sigma: torch.Tensor | None = None,
                   noise: torch.Tensor | None = None, generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """(B,) weighted masked MSE per sample and the (B,) sigmas used.

        y: (B, C, H, W) clean textures; mask (H, W) / (B, H, W) bool, True on the scalp.
        The loss of a sample is lambda(sigma) * mean over on-scalp texels and channels of
        (D(y + sigma eps, sigma) - y)^2.
        """
        if y.ndim != 4:
            raise ValueError(f"hairlib.prior.edm: EDMLoss expects y (B, C, H, W), got {tuple(y.shape)}")
        bsz = y.shape[0]
        if sigma is None:
            sigma = self.sample_sigma(bsz, y.device, generator)
        sigma = torch.as_tensor(sigma, dtype=y.dtype, device=y.device).reshape(-1).expand(bsz)
        if noise is None:
            noise = randn(y.shape, generator, y.device, y.dtype)
        x = y + sigma.reshape(-1, 1, 1, 1) * noise
        m = _mask_tensor(mask, y.shape, y.device).expand(bsz, 1, *y.shape[-2:])
        err = ((D(x, sigma) - y) ** 2 * m).sum(dim=(1, 2, 3))
        count = (m.sum(dim=(1, 2, 3)) * y.shape[1]).clamp_min(1.0)
        return loss_weight(sigma, self.sigma_data) * err / count, sigma

    def __call__(self, D, y: torch.Tensor, mask=None, generator: torch.Generator | None = None) -> torch.Tensor:
        """Scalar L_diff (batch mean)."""
        return self.per_sample(D, y, mask, generator=generator)[0].mean()


@contextmanager
def frozen(module: nn.Module):
    """Run ``module`` in eval mode with parameters excluded from autograd; restores afterwards.

    The graph built inside records no parameter leaves, so a later backward gives the
    parameters no gradient even though ``requires_grad`` is restored on exit.
    """
    flags = [(p, p.requires_grad) for p in module.parameters()]
    was_training = module.training
    try:
        for p, _ in flags:
            p.requires_grad_(False)
        module.eval()
        yield module
    finally:
        for p, f in flags:
            p.requires_grad_(f)
        module.train(was_training)


def prior_loss(D: EDMPrecond, Z: torch.Tensor, mask, generator: torch.Generator | None = None,
               num_samples: int = 1, factor: int = 8, P_mean: float = -1.2, P_std: float = 1.2) -> torch.Tensor:
    """L_prior = L_diff of random subsamples of a full latent texture, through the frozen D.

    Args:
        D: trained EDMPrecond (its weights are not changed and get no gradient).
        Z: (64, R, R) latent texture in VAE code units (R = 256 in the paper), typically
            requires_grad; divided by ``D.latent_scale`` before noising.
        mask: (R, R) bool, True on the scalp.
        num_samples: mini-batch of random offsets (s_i, s_j) in [0, factor - 1], each with
            fresh sigma and noise; the loss is averaged (the paper's main text).
    Returns:
        scalar tensor; gradients flow into the on-scalp texels of Z through both the clean
        target and D's input (proper back-propagation through F, not score distillation).
        Off-scalp texels are zeroed before noising, as in the training textures.
    """
    if Z.ndim != 3 or Z.shape[1] != Z.shape[2] or Z.shape[1] % factor:
        raise ValueError(f"hairlib.prior.edm: prior_loss expects Z (C, R, R) with R divisible by {factor}, got {tuple(Z.shape)}")
    m_full = torch.as_tensor(mask, device=Z.device).bool()
    if m_full.shape != Z.shape[1:]:
        raise ValueError(f"hairlib.prior.edm: prior_loss mask {tuple(m_full.shape)} vs texture {tuple(Z.shape)}")
    offs = torch.randint(0, factor, (num_samples, 2), generator=generator,
                         device=generator.device if generator is not None else 'cpu').cpu()
    m = torch.stack([m_full[int(i)::factor, int(j)::factor] for i, j in offs])
    # off-scalp texels are zero, as in the training textures (so they get no gradient)
    y = torch.stack([Z[:, int(i)::factor, int(j)::factor] for i, j in offs]) * m[:, None].to(Z.dtype)
    y = D.to_diffusion(y)
    loss = EDMLoss(D.sigma_data, P_mean, P_std)
    with frozen(D):
        return loss(D, y, m, generator=generator)
