"""The interface both Stage I backends implement (voxel grids, MLPs), so one renderer, one set of
losses and one exporter serve both.

Every point is in the unit frame (the scene's bounding sphere is the unit sphere; see
:mod:`hairlib.coarse.config`); SDF values are unit-frame lengths.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass
class FieldOutput:
    """Both fields at N points.

    Attributes:
        sdf_hair, sdf_bust: (N,) signed distances (negative inside), unit frame.
        grad_hair, grad_bust: (N, 3) their spatial gradients (normals before normalisation).
        feat_hair, feat_bust: (N, F) features for the shared colour field.
        beta: (N, 3) hair orientation field (tanh output, not normalised).
    """

    sdf_hair: torch.Tensor
    sdf_bust: torch.Tensor
    grad_hair: torch.Tensor
    grad_bust: torch.Tensor
    feat_hair: torch.Tensor
    feat_bust: torch.Tensor
    beta: torch.Tensor


class CoarseFields(nn.Module):
    """Base class: f_hair, f_bust, beta, the colour field c(x, v, n, l) and NeuS's sharpness s."""

    def __init__(self, init_inv_s: float) -> None:
        super().__init__()
        # NeuS: s = exp(10 v), v learned
        self.variance = nn.Parameter(torch.tensor(float(torch.log(torch.tensor(init_inv_s))) / 10.0))

    #: a lower bound on s set by the trainer each step (CoarseConfig.inv_s_floor_end; 0 = none)
    s_floor: float = 0.0

    def inv_s(self) -> torch.Tensor:
        """NeuS's sharpness s (scalar tensor): exp(10 v), at least ``s_floor``, clamped to [1e-3, 1e5]."""
        return torch.exp(self.variance * 10.0).clamp(max(1e-3, self.s_floor), 1e5)

    def prepare(self) -> None:
        """Called once per optimisation step (and before rendering) before any query; backends
        with per-step precomputation (the grid's finite-difference normals) do it here."""

    def forward(self, x: torch.Tensor, with_grad: bool = True) -> FieldOutput:  # pragma: no cover - abstract
        """All fields at x (N, 3); ``with_grad``: gradients differentiable for the Eikonal term."""
        raise NotImplementedError

    def sdf(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:  # pragma: no cover - abstract
        """(f_hair, f_bust) at x (N, 3) -> two (N,) tensors (for sampling and sphere tracing)."""
        raise NotImplementedError

    def bust_sdf_and_grad(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:  # pragma: no cover
        """f_bust (N,) and its gradient (N, 3) at x (N, 3), differentiable (for L_head)."""
        raise NotImplementedError

    def beta_at(self, x: torch.Tensor) -> torch.Tensor:  # pragma: no cover - abstract
        """Orientation field beta (N, 3) at x (N, 3)."""
        raise NotImplementedError

    def colour(self, x: torch.Tensor, view: torch.Tensor, normal: torch.Tensor,
               feature: torch.Tensor) -> torch.Tensor:  # pragma: no cover - abstract
        """Radiance (N, 3) in [0, 1] at x (N, 3) seen along unit ``view`` (N, 3), blended normal and feature."""
        raise NotImplementedError

    def regularisers(self) -> dict[str, torch.Tensor]:
        """Backend-specific extra loss terms (name -> weighted-later scalar)."""
        return {}

    def param_groups(self, lr: float, lr_grid: float) -> list[dict]:
        """Adam parameter groups (each with a base ``lr``)."""
        return [{"params": list(self.parameters()), "lr": lr, "base_lr": lr}]


def positional_encoding(x: torch.Tensor, harmonics: int) -> torch.Tensor:
    """NeRF's encoding [x, sin(2^k x), cos(2^k x)], k < harmonics: (N, D) -> (N, D (1 + 2 harmonics))."""
    if harmonics <= 0:
        return x
    freqs = 2.0 ** torch.arange(harmonics, device=x.device, dtype=x.dtype)
    xf = x[..., None, :] * freqs[:, None]
    return torch.cat([x, torch.sin(xf).flatten(-2), torch.cos(xf).flatten(-2)], -1)
