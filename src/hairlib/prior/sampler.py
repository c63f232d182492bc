"""EDM's deterministic/stochastic Heun sampler (Karras et al. 2022, Algorithm 2).

Noise levels sigma_i = (sigma_max^(1/rho) + i/(N-1) (sigma_min^(1/rho) - sigma_max^(1/rho)))^rho,
i = 0..N-1, then sigma_N = 0. Each step is an Euler step of dx/dsigma = (x - D(x, sigma)) / sigma
with a second-order (Heun) correction except into sigma = 0. With S_churn > 0, noise is
added first to raise sigma_i to sigma_hat = (1 + gamma) sigma_i (gamma = min(S_churn / N,
sqrt(2) - 1) inside [S_min, S_max]).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from hairlib.prior.edm import randn

Denoiser = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def sigma_steps(num_steps: int = 18, sigma_min: float = 0.002, sigma_max: float = 80.0, rho: float = 7.0,
                device=None) -> torch.Tensor:
    """(num_steps + 1,) float64 decreasing noise levels ending with 0."""
    if num_steps < 1:
        raise ValueError(f"hairlib.prior.sampler: num_steps must be >= 1, got {num_steps}")
    if not 0 < sigma_min < sigma_max:
        raise ValueError(f"hairlib.prior.sampler: need 0 < sigma_min < sigma_max, got {sigma_min}, {sigma_max}")
    i = torch.arange(num_steps, dtype=torch.float64, device=device)
    denom = max(num_steps - 1, 1)
    t = (sigma_max ** (1 / rho) + i / denom * (sigma_min ** (1 / rho) - sigma_max ** (1 / rho))) ** rho
    return torch.cat([t, torch.zeros(1, dtype=torch.float64, device=device)])


@torch.no_grad()
def edm_sampler(D: Denoiser, shape: tuple[int, ...], *, num_steps: int = 18, sigma_min: float = 0.002,
                sigma_max: float = 80.0, rho: float = 7.0, S_churn: float = 0.0, S_min: float = 0.0,
                S_max: float = float("inf"), S_noise: float = 1.0, generator: torch.Generator | None = None,
                device="cpu", noise_scale: float = 1.0) -> torch.Tensor:
    """Draw samples x_0 ~ p_data with the Heun sampler.

    Args:
        D: denoiser ``D(x (B, ...), sigma (B,)) -> (B, ...)``, e.g. an EDMPrecond.
        shape: (B, C, H, W) of the samples (Z_LR: (B, 64, 32, 32)).
        noise_scale: the first noise draw x_0 ~ N(0, (noise_scale sigma_max)^2) (< 1: a lower-temperature draw).
    Returns:
        (B, C, H, W) float32 samples in latent units.
    """
    t = sigma_steps(num_steps, sigma_min, sigma_max, rho, device=device)
    x = randn(shape, generator, device, torch.float64) * t[0] * float(noise_scale)
    bsz = shape[0]

    def den(xx: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        return D(xx.float(), s.float().expand(bsz)).double()

    for i in range(num_steps):
        t_cur, t_next = t[i], t[i + 1]
        gamma = min(S_churn / num_steps, math.sqrt(2) - 1) if S_min <= float(t_cur) <= S_max else 0.0
        t_hat = t_cur + gamma * t_cur
        if gamma > 0:
            x = x + (t_hat**2 - t_cur**2).sqrt() * S_noise * randn(shape, generator, device, torch.float64)
        d = (x - den(x, t_hat.reshape(1))) / t_hat
        x_next = x + (t_next - t_hat) * d
        if i < num_steps - 1:
            d2 = (x_next - den(x_next, t_next.reshape(1))) / t_next
            x_next = x + (t_next - t_hat) * (0.5 * d + 0.5 * d2)
        x = x_next
    return x.float()


# ------------------------------------------------------------ hairstyles
def strand_stats(strands, head_center: np.ndarray) -> dict[str, np.ndarray]:
    """Per-strand realism statistics of a StrandSet of uniform strands (world, metres).

    Returns (N,) arrays: ``length`` (m), ``curvature`` (mean |b_l x b_(l+1)| of unit segment
    directions, unitless), ``dir_up`` (+y component of the unit root-to-tip direction) and
    ``dir_out`` (its component along the root's direction from ``head_center``).
    """
    arr = strands.as_array().astype(np.float64)
    seg = np.diff(arr, axis=1)
    seglen = np.linalg.norm(seg, axis=2)
    b = seg / np.maximum(seglen[..., None], 1e-12)
    curv = np.linalg.norm(np.cross(b[:, :-1], b[:, 1:]), axis=2).mean(1) if arr.shape[1] > 2 else np.zeros(len(arr))
    rt = arr[:, -1] - arr[:, 0]
    rt /= np.maximum(np.linalg.norm(rt, axis=1, keepdims=True), 1e-12)
    radial = arr[:, 0] - np.asarray(head_center, np.float64)
    radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-12)
    return {"length": seglen.sum(1), "curvature": curv, "dir_up": rt[:, 1], "dir_out": (rt * radial).sum(1)}


def _preview_png(path: Path, strands, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(8, 4.2))
    for ax, (a, b, name) in zip(axes, ((0, 1, "front (x, y)"), (2, 1, "side (z, y)"))):
        for s in strands.split():
            ax.plot(s[:, a], s[:, b], lw=0.3, color="saddlebrown", alpha=0.6)
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=9)
        ax.tick_params(labelsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def sample_hairstyles(out_dir: str | Path, n: int, *, model: Denoiser, vae, head, vertices: np.ndarray | None = None,
                      in_channels: int = 64, num_steps: int = 18, offset: tuple[int, int] = (4, 4),
                      seed: int = 0, S_churn: float = 0.0, device="cpu", num_strands: int = 1024,
                      written: int | None = None) -> list:
    """Sample ``n`` Z_LR (C, 32, 32) and decode each into a ``num_strands``-strand hairstyle.

    Samples are drawn in the diffusion's scaled space and multiplied by ``model.latent_scale``
    (1 for a plain denoiser) into VAE codes. Texel (q, r) of a sample sits at texel
    (s_i + 8q, s_j + 8r) of the 256 x 256 scalp grid for ``offset`` (s_i, s_j); strands are
    rooted at ``num_strands`` random on-scalp texels of that grid, their codes interpolated
    from the sample's on-scalp texels
    (:func:`hairlib.prior.textures.texture_to_random_strands`; the template scalp covers ~43%
    of the UV square, ~443 of the 1024 LR texels). Writes ``sample_{k:03d}.hair`` and
    ``sample_{k:03d}.png`` (front and side line plots) into ``out_dir`` for the first ``written``
    samples (None: all n).

    Returns:
        list of the n decoded StrandSets (world, metres).
    """
    from hairlib.io.strands import write_strands
    from hairlib.prior.textures import texture_to_random_strands

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gen = torch.Generator().manual_seed(int(seed))
    z = edm_sampler(model, (int(n), int(in_channels), 32, 32), num_steps=num_steps, S_churn=S_churn,
                    generator=gen, device=device).cpu()
    z = z * float(getattr(model, "latent_scale", 1.0))  # the diffusion's scaled space -> VAE codes
    result = []
    for k in range(int(n)):
        hs = texture_to_random_strands(z[k], np.ones(z.shape[-2:], bool), head, vertices, vae, num_strands=num_strands,
                                       grid_resolution=256, offset=offset, seed=int(seed) * 1000 + k)
        if written is None or k < int(written):
            write_strands(out / f"sample_{k:03d}.hair", hs)
            _preview_png(out / f"sample_{k:03d}.png", hs, f"diffusion sample {k}: {hs.num_strands} strands")
        result.append(hs)
    return result
