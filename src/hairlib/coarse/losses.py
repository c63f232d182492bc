"""Stage I's losses (supplement, "Coarse volumetric reconstruction"; weights in :class:`CoarseConfig`).

* L_color: L1 between rendered and observed colour over the person mask (NeuS with masks).
* L_mask: BCE of the accumulated opacities against the masks: O^hair vs the hair mask and
  O^hair + O^bust vs the person mask.
* L_reg (Eikonal): (|grad f| - 1)^2 of both SDFs at the ray samples and the head samples.
* L_head: |f_bust| + 0.1 (1 - grad f_bust . n) on head-mesh surface samples,
  0.1 exp(-gamma |f_bust|) at ray samples outside the head mesh, |alpha^hair| at ray samples inside.
* L_dir: the undirected angle between the projected beta(x_s) and the Gabor angle, weighted by
  hair mask x confidence (1 / Var^2) and normalised by the weights' sum.

Means replace the paper's sums so weights do not depend on batch sizes.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from hairlib.geometry.cameras import CameraBatch


def color_loss(rgb: torch.Tensor, target: torch.Tensor, person: torch.Tensor) -> torch.Tensor:
    """L1 over the person mask: rgb, target (R, 3) in [0, 1]; person (R,) in [0, 1]."""
    return ((rgb - target).abs().sum(-1) * person).sum() / (3 * person.sum().clamp_min(1.0))


def mask_loss(o_hair: torch.Tensor, o_bust: torch.Tensor, m_hair: torch.Tensor, m_person: torch.Tensor) -> torch.Tensor:
    """BCE(O^hair, M^hair) + BCE(O^hair + O^bust, M^person), all (R,) in [0, 1]."""
    eps = 1e-3
    ph = o_hair.clamp(eps, 1 - eps)
    pp = (o_hair + o_bust).clamp(eps, 1 - eps)
    return F.binary_cross_entropy(ph, m_hair) + F.binary_cross_entropy(pp, m_person)


def eikonal_loss(*grads: torch.Tensor) -> torch.Tensor:
    """Mean (|g| - 1)^2 over every (..., 3) gradient tensor given."""
    return sum(((g.norm(dim=-1) - 1.0) ** 2).mean() for g in grads) / max(len(grads), 1)  # type: ignore[return-value]


def head_loss(sdf_surf: torch.Tensor, grad_surf: torch.Tensor, normals: torch.Tensor, sdf_bust_out: torch.Tensor,
              alpha_hair_in: torch.Tensor, gamma: float) -> torch.Tensor:
    """L_head (supplement eq.): surface samples sdf_surf (K,), grad_surf, normals (K, 3) unit outward;
    f_bust at ray samples outside the head mesh (M,); alpha^hair at ray samples inside it (P,)."""
    cos = (F.normalize(grad_surf, dim=-1) * normals).sum(-1)
    surf = sdf_surf.abs().mean() + 0.1 * (1.0 - cos).mean()
    out = 0.1 * torch.exp(-gamma * sdf_bust_out.abs()).mean() if sdf_bust_out.numel() else sdf_surf.new_zeros(())
    inside = alpha_hair_in.abs().mean() if alpha_hair_in.numel() else sdf_surf.new_zeros(())
    return surf + out + inside


def projected_angle(cams: CameraBatch, view: torch.Tensor, x: torch.Tensor, beta: torch.Tensor,
                    eps: float = 1e-3) -> torch.Tensor:
    """Image angle of the 3D line through x (R, 3) along beta (R, 3) in camera ``view`` (R,):
    the angle from the image +y axis towards +x, mod pi, in [0, pi) — the convention of
    :data:`hairlib.preprocess.orientation.ANGLE_CONVENTION`. Differentiable in beta."""
    b = beta / beta.norm(dim=-1, keepdim=True).clamp_min(1e-6)
    P = torch.stack([x + eps * b, x - eps * b], 1)  # (R, 2, 3)
    xc = torch.einsum("rij,rnj->rni", cams.R[view], P) + cams.t[view][:, None]
    uvw = torch.einsum("rij,rnj->rni", cams.K[view], xc)
    uv = uvw[..., :2] / uvw[..., 2:3].clamp_min(1e-6)
    dxy = uv[:, 0] - uv[:, 1]
    a = torch.atan2(dxy[:, 0], dxy[:, 1])  # from +y towards +x: (dx, dy) = (sin a, cos a)
    return torch.remainder(a, math.pi)


def undirected_angle_error(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """min(|d|, |d - pi|, |d + pi|) with d = a - b (angles in [0, pi)): in [0, pi/2], radians."""
    d = a - b
    return torch.minimum(d.abs(), torch.minimum((d - math.pi).abs(), (d + math.pi).abs()))


def dir_loss(pred: torch.Tensor, target: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """L_dir: sum(weight x angle error) / sum(weight); pred, target (R,) radians; weight (R,) >= 0."""
    if pred.numel() == 0:
        return pred.new_zeros(())
    return (weight * undirected_angle_error(pred, target)).sum() / weight.sum().clamp_min(1e-8)
