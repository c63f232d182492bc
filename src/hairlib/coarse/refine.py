"""Camera refinement (BARF-style learned pose corrections) for video subjects.

Each view v gets a correction (omega_v, tau_v) (axis-angle, rad; translation, unit frame), zero at
the start, applied to the world-to-camera pose: R'_v = exp([omega_v]_x) R_v, t'_v = exp([omega_v]_x) t_v + tau_v.
The first view is the anchor (its correction stays zero) so the corrections cannot drift as a
whole. Corrections are learned for the first ``refine_until`` part of training, then frozen.
"""

from __future__ import annotations

import torch
from torch import nn

from hairlib.geometry.cameras import CameraBatch


def so3_exp(w: torch.Tensor) -> torch.Tensor:
    """Rodrigues: axis-angle (N, 3) -> rotation matrices (N, 3, 3), smooth at zero."""
    theta2 = (w * w).sum(-1, keepdim=True)[..., None]
    theta = torch.sqrt(theta2 + 1e-12)
    K = torch.zeros(w.shape[0], 3, 3, dtype=w.dtype, device=w.device)
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    K = K - K.transpose(1, 2)
    small = theta2 < 1e-8
    a = torch.where(small, 1 - theta2 / 6, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(theta)) / (theta2 + 1e-12))
    eye = torch.eye(3, dtype=w.dtype, device=w.device).expand_as(K)
    return eye + a * K + b * (K @ K)


class PoseCorrection(nn.Module):
    """Per-view pose corrections for V views (view 0 anchored)."""

    def __init__(self, num_views: int) -> None:
        super().__init__()
        self.omega = nn.Parameter(torch.zeros(num_views, 3))
        self.tau = nn.Parameter(torch.zeros(num_views, 3))

    def forward(self, cams: CameraBatch) -> CameraBatch:
        """The corrected cameras (differentiable in the corrections)."""
        anchor = torch.ones(len(cams), 1, device=cams.device)
        anchor[0] = 0.0
        dR = so3_exp(self.omega * anchor)
        R = dR @ cams.R
        t = torch.einsum("bij,bj->bi", dR, cams.t) + self.tau * anchor
        return CameraBatch(cams.K, R, t, cams.width, cams.height)


def pose_errors(a: CameraBatch, b: CameraBatch) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-view rotation angle (rad) and camera-centre distance between two batches: (V,), (V,)."""
    rel = a.R @ b.R.transpose(1, 2)
    cos = ((rel.diagonal(dim1=1, dim2=2).sum(-1) - 1) / 2).clamp(-1, 1)
    return torch.arccos(cos), (a.centers - b.centers).norm(dim=-1)
