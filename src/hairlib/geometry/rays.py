"""Pixel rays of a camera batch and their near/far bounds from the scene's bounding sphere.

The bounding sphere is NeuS's: ``scale_mat`` maps the unit sphere onto the region of interest,
X_world = scale_mat @ X_unit (homogeneous), so its centre is ``scale_mat[:3, 3]`` and its radius
``scale_mat[0, 0]`` (an isotropic scale, as :func:`hairlib.io.cameras.check_scale_mat` enforces).
"""

from __future__ import annotations

import numpy as np
import torch

from hairlib.geometry.cameras import CameraBatch


def bounding_sphere(scale_mat: np.ndarray | torch.Tensor) -> tuple[torch.Tensor, float]:
    """Centre (3,) and radius (scene units) of the unit sphere under NeuS ``scale_mat`` (4, 4)."""
    S = torch.as_tensor(np.asarray(scale_mat, dtype=np.float64) if not torch.is_tensor(scale_mat) else scale_mat)
    return S[:3, 3].float(), float(S[0, 0])


def pixel_rays(cams: CameraBatch, view: torch.Tensor, uv: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """World-frame rays through pixel positions.

    Args:
        cams: the camera batch.
        view: (R,) int64 view index of each ray.
        uv: (R, 2) pixel coordinates (u column, v row; integer = pixel centre).
    Returns:
        origins: (R, 3) camera centres; dirs: (R, 3) unit directions, world frame.
    """
    K, R = cams.K[view], cams.R[view]
    ones = torch.ones_like(uv[:, :1])
    d_cam = torch.einsum("rij,rj->ri", torch.linalg.inv(K), torch.cat([uv.to(K.dtype), ones], -1))
    d = torch.einsum("rji,rj->ri", R, d_cam)
    return cams.centers[view], d / d.norm(dim=-1, keepdim=True)


def near_far_sphere(origins: torch.Tensor, dirs: torch.Tensor, center: torch.Tensor, radius: float,
                    min_near: float = 0.0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Where rays enter and leave a sphere.

    Args:
        origins, dirs: (R, 3) ray origins and unit directions.
        center: (3,) sphere centre; radius: its radius (scene units).
        min_near: a lower bound on ``near`` (rays starting inside the sphere start here).
    Returns:
        near, far: (R,) ray parameters (distances along the unit direction); hit: (R,) bool. Rays
        that miss get near = far = the distance of closest approach.
    """
    oc = origins - center.to(origins)
    b = (oc * dirs).sum(-1)
    c = (oc * oc).sum(-1) - radius ** 2
    disc = b * b - c
    hit = disc > 0
    s = torch.sqrt(disc.clamp_min(0))
    near = (-b - s).clamp_min(min_near)
    far = (-b + s).clamp_min(min_near)
    return near, far, hit


def sample_pixels(cams: CameraBatch, num_rays: int, generator: torch.Generator | None = None,
                  views: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Uniformly random pixel centres.

    Args:
        num_rays: R.
        views: (R,) view of each ray; by default uniform over the batch.
    Returns:
        view: (R,) int64; ij: (R, 2) int64 (row, column) of each pixel (so uv = ij.flip(-1)).
    """
    dev = cams.device
    if views is None:
        views = torch.randint(0, len(cams), (num_rays,), device=dev, generator=generator)
    h, w = cams.height[views], cams.width[views]
    r = torch.rand(num_rays, 2, device=dev, generator=generator)
    i = (r[:, 0] * h).long().clamp_max(h - 1)
    j = (r[:, 1] * w).long().clamp_max(w - 1)
    return views, torch.stack([i, j], -1)
