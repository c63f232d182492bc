"""NeuS volume rendering of the two SDFs with one shared colour field (paper Sec. 3.3, supplement).

Per section i along a ray, alpha^hair_i and alpha^bust_i are NeuS's discrete opacities
(logistic CDF Phi_s of the SDF at the section's ends, s = inv_s learned), alpha_i =
min(alpha^hair_i + alpha^bust_i, 1), T_i = prod_{j<i} (1 - alpha_j), colour
c_hat = sum_i T_i alpha_i c(x_i, v, n_i, l_i) with w_i = alpha^bust_i / (alpha^bust_i + alpha^hair_i + 1e-5),
l_i = w_i l^bust + (1 - w_i) l^hair, n_i = w_i grad f_bust + (1 - w_i) grad f_hair;
masks O^hair = sum_i T_i alpha^hair_i, O^bust = sum_i T_i alpha^bust_i.
Unit frame throughout (:mod:`hairlib.coarse.config`).
"""

from __future__ import annotations

import torch

from .fields_base import CoarseFields
from .sampler import hierarchical_z


def neus_alpha(sdf: torch.Tensor, grad: torch.Tensor, d: torch.Tensor, dist: torch.Tensor, inv_s: torch.Tensor,
               cos_ratio: float) -> torch.Tensor:
    """NeuS opacity of each section from the SDF at its midpoint.

    Args:
        sdf: (R, S) SDF at section midpoints; grad: (R, S, 3) its gradient; d: (R, 3) unit ray
        directions; dist: (R, S) section lengths; inv_s: scalar s; cos_ratio: annealing in [0, 1]
        (0: early training, cos = -relu(-cos/2 + 1/2); 1: cos = -relu(-cos)).
    Returns:
        (R, S) alpha in [0, 1].
    """
    true_cos = (d[:, None, :] * grad).sum(-1)
    cos = -(torch.relu(-true_cos * 0.5 + 0.5) * (1.0 - cos_ratio) + torch.relu(-true_cos) * cos_ratio)
    prev = torch.sigmoid((sdf - cos * dist * 0.5) * inv_s)
    nxt = torch.sigmoid((sdf + cos * dist * 0.5) * inv_s)
    return ((prev - nxt + 1e-5) / (prev + 1e-5)).clamp(0.0, 1.0)


def render_rays(fields: CoarseFields, o: torch.Tensor, d: torch.Tensor, near: torch.Tensor, far: torch.Tensor, *,
                n_samples: int, n_importance: int, up_sample_steps: int, cos_ratio: float = 1.0,
                jitter: torch.Tensor | None = None, keep_samples: bool = False) -> dict[str, torch.Tensor]:
    """Render R rays (unit frame).

    Args:
        o, d: (R, 3) origins and unit directions; near, far: (R,) bounds (near == far renders empty).
        jitter: (R, n_samples) in [0, 1) for stratified training samples, or None (midpoints).
        keep_samples: also return the per-sample tensors the losses need.
    Returns:
        ``rgb`` (R, 3), ``hair``, ``bust``, ``person`` (R,) accumulated opacities, ``depth`` (R,),
        ``normal`` (R, 3) (weighted blended normal); with ``keep_samples`` also ``pts`` (R, S, 3),
        ``grad_hair``, ``grad_bust`` (R, S, 3), ``alpha_hair``, ``sdf_bust`` (R, S).
    """
    R = o.shape[0]
    z = hierarchical_z(fields.sdf, o, d, near, far, n_samples, n_importance, up_sample_steps, jitter)
    S = z.shape[1]
    dist = torch.cat([z[:, 1:] - z[:, :-1], ((far - near) / max(S, 1))[:, None]], -1).clamp_min(0)
    mid = z + 0.5 * dist
    pts = o[:, None] + d[:, None] * mid[..., None]
    f = fields(pts.reshape(-1, 3))
    shape3 = (R, S, 3)
    gh, gb = f.grad_hair.reshape(shape3), f.grad_bust.reshape(shape3)
    inv_s = fields.inv_s()
    ah = neus_alpha(f.sdf_hair.reshape(R, S), gh, d, dist, inv_s, cos_ratio)
    ab = neus_alpha(f.sdf_bust.reshape(R, S), gb, d, dist, inv_s, cos_ratio)
    alpha = (ah + ab).clamp_max(1.0)
    T = torch.cumprod(torch.cat([torch.ones_like(alpha[:, :1]), 1.0 - alpha + 1e-7], -1), -1)[:, :-1]
    weights = T * alpha
    w = (ab / (ab + ah + 1e-5))[..., None]
    normal = w * gb + (1 - w) * gh
    feat = w * f.feat_bust.reshape(R, S, -1) + (1 - w) * f.feat_hair.reshape(R, S, -1)
    view = d[:, None].expand(R, S, 3)
    rgb_s = fields.colour(pts.reshape(-1, 3), view.reshape(-1, 3), normal.reshape(-1, 3),
                          feat.reshape(R * S, -1)).reshape(shape3)
    out = {
        "rgb": (weights[..., None] * rgb_s).sum(1),
        "hair": (T * ah).sum(1),
        "bust": (T * ab).sum(1),
        "person": weights.sum(1),
        "depth": (weights * mid).sum(1),
        "normal": (weights[..., None] * normal).sum(1),
    }
    if keep_samples:
        out.update(pts=pts, grad_hair=gh, grad_bust=gb, alpha_hair=ah, sdf_bust=f.sdf_bust.reshape(R, S))
    return out


def render_image_rays(fields: CoarseFields, o: torch.Tensor, d: torch.Tensor, near: torch.Tensor, far: torch.Tensor,
                      hit: torch.Tensor, chunk: int, **kw) -> dict[str, torch.Tensor]:
    """Render many rays in chunks of ``chunk`` without gradients (memory bounded at any image size);
    rays with ``hit`` False (outside the hull) render empty. Returns the keys of :func:`render_rays`
    (without the per-sample ones), each (R, ...)."""
    R = o.shape[0]
    keys = {"rgb": 3, "hair": 0, "bust": 0, "person": 0, "depth": 0, "normal": 3}
    out = {k: torch.zeros((R, c) if c else (R,), device=o.device) for k, c in keys.items()}
    idx = torch.nonzero(hit).flatten()
    with torch.no_grad():
        fields.prepare()
        for s in range(0, idx.numel(), chunk):
            j = idx[s:s + chunk]
            r = render_rays(fields, o[j], d[j], near[j], far[j], **kw)
            for k in keys:
                out[k][j] = r[k].to(out[k].dtype)
    return out
