"""Ray sampling for Stage I: training rays per step, the visual hull that carves empty space,
NeuS's hierarchical up-sampling on both SDFs, and sphere tracing of f_hair.

All points are in the unit frame (:mod:`hairlib.coarse.config`).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from hairlib.geometry.cameras import CameraBatch


# ----------------------------------------------------------------- visual hull (empty-space skipping)
def visual_hull(cams: CameraBatch, person: torch.Tensor, res: int, dilate_px: int) -> torch.Tensor:
    """Occupancy (res, res, res) bool over [-1, 1]^3 (axis i along x): voxels whose centre projects
    inside the dilated person mask of every view that sees it (views it falls outside of do not carve).

    Args:
        cams: V cameras, unit frame. person: (V, H, W) float masks in [0, 1].
    """
    import cv2

    a = torch.linspace(-1, 1, res)
    X = torch.stack(torch.meshgrid(a, a, a, indexing="ij"), -1).reshape(-1, 3).to(cams.device)
    occ = torch.ones(X.shape[0], dtype=torch.bool, device=cams.device)
    k = np.ones((2 * dilate_px + 1, 2 * dilate_px + 1), np.uint8)
    half = 1.0 / (res - 1) * 1.75  # a voxel's half diagonal, unit frame
    for v in range(len(cams)):
        m = (person[v].cpu().numpy() > 0.5).astype(np.uint8)
        m = torch.as_tensor(cv2.dilate(m, k) if dilate_px > 0 else m, device=cams.device)
        uv, z = cams[v].project(X)
        uv, z = uv[0], z[0]
        # a voxel stays when any pixel within its projected half-diagonal is in the mask: dilate by it
        f = float(cams.K[v, 0, 0])
        r = torch.ceil(half * f / z.clamp_min(1e-3)).long()
        H, W = m.shape
        u, w_ = uv[:, 0].round().long(), uv[:, 1].round().long()
        inside = (u >= 0) & (u < W) & (w_ >= 0) & (w_ < H) & (z > 0)
        # integral image for the box test
        S = torch.zeros(H + 1, W + 1, dtype=torch.int64, device=cams.device)
        S[1:, 1:] = m.long().cumsum(0).cumsum(1)
        r = r.clamp(0, 64)
        u0, u1 = (u - r).clamp(0, W), (u + r + 1).clamp(0, W)
        v0, v1 = (w_ - r).clamp(0, H), (w_ + r + 1).clamp(0, H)
        box = S[v1, u1] - S[v0, u1] - S[v1, u0] + S[v0, u0]
        occ &= ~inside | (box > 0)
    return occ.reshape(res, res, res)


def hull_interval(occ: torch.Tensor, o: torch.Tensor, d: torch.Tensor, near: torch.Tensor, far: torch.Tensor,
                  n_probe: int | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Shrink [near, far] of each ray (R,) to the part that passes through the hull ``occ``.

    Returns near', far' (R,) and ``hit`` (R,) bool (False: the ray misses the hull and renders empty).
    """
    res = occ.shape[0]
    n = n_probe or 2 * res
    t = torch.linspace(0, 1, n, device=o.device)
    z = near[:, None] + (far - near)[:, None] * t
    pts = o[:, None] + d[:, None] * z[..., None]
    g = pts.flip(-1).reshape(1, -1, 1, 1, 3)
    occv = F.grid_sample(occ[None, None].float(), g, mode="nearest", padding_mode="zeros", align_corners=True)
    occv = occv.reshape(z.shape) > 0.5
    hit = occv.any(-1) & (far > near)
    idx = torch.arange(n, device=o.device).expand_as(z)
    first = torch.where(occv, idx, n).min(-1).values.clamp_max(n - 1)
    last = torch.where(occv, idx, -1).max(-1).values.clamp_min(0)
    step = (far - near) / (n - 1)
    new_near = torch.maximum(near, near + (first.float() - 1) * step)
    new_far = torch.minimum(far, near + (last.float() + 1) * step)
    return torch.where(hit, new_near, near), torch.where(hit, new_far, near), hit


# ----------------------------------------------------------------- NeuS sampling
def sample_pdf(z: torch.Tensor, weights: torch.Tensor, n: int) -> torch.Tensor:
    """Deterministic inverse-CDF samples (R, n) of the piecewise-constant pdf ``weights`` (R, S-1)
    over the sections of ``z`` (R, S) (NeRF / NeuS ``sample_pdf`` with det=True)."""
    w = weights + 1e-5
    pdf = w / w.sum(-1, keepdim=True)
    cdf = torch.cat([torch.zeros_like(pdf[:, :1]), pdf.cumsum(-1)], -1)
    u = torch.linspace(0.5 / n, 1 - 0.5 / n, n, device=z.device).expand(z.shape[0], n).contiguous()
    idx = torch.searchsorted(cdf, u, right=True)
    lo, hi = (idx - 1).clamp(0, z.shape[1] - 1), idx.clamp(0, z.shape[1] - 1)
    c0, c1 = cdf.gather(1, lo), cdf.gather(1, hi)
    z0, z1 = z.gather(1, lo), z.gather(1, hi)
    den = torch.where(c1 - c0 < 1e-5, torch.ones_like(c0), c1 - c0)
    return z0 + (u - c0) / den * (z1 - z0)


def _section_alpha(sdf: torch.Tensor, z: torch.Tensor, inv_s: float) -> torch.Tensor:
    """NeuS ``up_sample``'s opacity of each section (R, S-1) from SDF values at z (R, S), with the
    slope estimated from neighbouring samples (clamped to be non-increasing)."""
    prev, nxt = sdf[:, :-1], sdf[:, 1:]
    mid = 0.5 * (prev + nxt)
    cos = (nxt - prev) / (z[:, 1:] - z[:, :-1] + 1e-5)
    prev_cos = torch.cat([torch.zeros_like(cos[:, :1]), cos[:, :-1]], -1)
    cos = torch.minimum(prev_cos, cos).clamp(-1e3, 0.0)
    dist = z[:, 1:] - z[:, :-1]
    p = torch.sigmoid((mid - cos * dist * 0.5) * inv_s)
    q = torch.sigmoid((mid + cos * dist * 0.5) * inv_s)
    return ((p - q + 1e-5) / (p + 1e-5)).clamp(0, 1)


@torch.no_grad()
def hierarchical_z(sdf_fn, o: torch.Tensor, d: torch.Tensor, near: torch.Tensor, far: torch.Tensor,
                   n_samples: int, n_importance: int, steps: int, jitter: torch.Tensor | None = None) -> torch.Tensor:
    """Sample depths (R, n_samples + n_importance), sorted: uniform in [near, far] (``jitter`` (R, n_samples)
    in [0, 1) stratifies them), then ``steps`` rounds of up-sampling on the blended opacity
    alpha = min(alpha_hair + alpha_bust, 1) with s = 64 2^i (NeuS).

    Args:
        sdf_fn: x (N, 3) -> (f_hair (N,), f_bust (N,)).
    """
    R = o.shape[0]
    t = (torch.arange(n_samples, device=o.device, dtype=o.dtype) + (0.5 if jitter is None else jitter)) / n_samples
    z = near[:, None] + (far - near)[:, None] * t
    if n_importance == 0 or steps == 0:
        return z
    pts = (o[:, None] + d[:, None] * z[..., None]).reshape(-1, 3)
    sh, sb = (v.reshape(R, -1) for v in sdf_fn(pts))
    per = n_importance // steps
    for i in range(steps):
        s = 64.0 * 2 ** i
        a = (_section_alpha(sh, z, s) + _section_alpha(sb, z, s)).clamp_max(1.0)
        T = torch.cumprod(torch.cat([torch.ones_like(a[:, :1]), 1 - a + 1e-7], -1), -1)[:, :-1]
        new = sample_pdf(z, T * a, per)
        p = (o[:, None] + d[:, None] * new[..., None]).reshape(-1, 3)
        nh, nb = (v.reshape(R, -1) for v in sdf_fn(p))
        z, order = torch.sort(torch.cat([z, new], -1), -1)
        sh = torch.cat([sh, nh], -1).gather(1, order)
        sb = torch.cat([sb, nb], -1).gather(1, order)
    return z


@torch.no_grad()
def sphere_trace(sdf_fn, o: torch.Tensor, d: torch.Tensor, near: torch.Tensor, far: torch.Tensor,
                 steps: int) -> tuple[torch.Tensor, torch.Tensor]:
    """March from ``near`` along d by f_hair for ``steps`` steps (the official code: 20).

    Args:
        sdf_fn: x (N, 3) -> f_hair (N,).
    Returns:
        x_s (R, 3) the points reached; ``converged`` (R,) bool: |f_hair(x_s)| small and t < far.
    """
    t = near.clone()
    for _ in range(steps):
        f = sdf_fn(o + d * t[:, None])
        t = torch.minimum(t + f.clamp_min(-0.05), far)
    x = o + d * t[:, None]
    f = sdf_fn(x)
    return x, (f.abs() < 1e-2) & (t < far)
