"""Rendering strands directly: ribbons + soft rasteriser (appearance, silhouette) and hard-rasterised
projected orientations (supplement, "Soft rendering"; the official ``Renderer.forward``).

Orientation channels (``ORIENTATION_CHANNELS``), per pixel of the nearest strand segment, all in [0, 1]:
  0: theta / pi, the projected segment direction as an angle in [0, pi) measured from image +y
     (down) towards +x (right), hairlib's ``ANGLE_CONVENTION`` (preprocess/orientation.py);
  1: max(cos theta, 0); 2: sin theta (>= 0 on [0, pi)); 3: max(-cos theta, 0)
(the paper's sine and cosine with the cosine split into its positive and negative parts, plus the
raw angle, as the official code feeds them). Zero where no strand covers the pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from hairlib.geometry.cameras import CameraBatch
from hairlib.render.quads import strand_inside_edges, strand_quads
from hairlib.render.raster import RasterOutput, camera_for_size, hard_rasterize, soft_rasterize

ORIENTATION_CHANNELS = ("theta_over_pi", "cos_pos", "sin", "cos_neg")


def _occluder_args(occluder):
    """Raster keyword arguments of an occluder: (verts, faces), or its precomputed (H, W) depth map."""
    if occluder is None:
        return {}
    if torch.is_tensor(occluder):
        return {"occluder_depth": occluder}
    verts, faces = occluder
    return {"occluder_verts": verts, "occluder_faces": faces}


def render_strands(strands: torch.Tensor, cam: CameraBatch, image_size: tuple[int, int], half_width: float,
                   features: torch.Tensor | None = None, *,
                   occluder: tuple[torch.Tensor, torch.Tensor] | None = None, outline: bool = True,
                   **soft_kwargs) -> RasterOutput:
    """Soft-render strands as camera-facing ribbons.

    Args:
        strands: (N, L, 3) world frame, scene units (metres); gradients flow to them.
        cam: CameraBatch with one view (rescaled to ``image_size`` when its size differs).
        image_size: (H, W) pixels.
        half_width: ribbon half width, scene units (official: 0.0005 m).
        features: (N, L, C) per strand point (interpolated along and across the ribbon) or
            (N, C) per strand (constant on its faces); None for silhouette and depth only.
        occluder: optional (verts (V, 3), faces (F, 3)) opaque mesh, world frame (the bust), or its
            (H, W) :func:`hairlib.render.raster.occluder_depth_map` for this camera and size.
        outline: measure inside distances to the ribbon outline (no seams at quad diagonals
            and segment joints, :func:`strand_inside_edges`); False: PyTorch3D's per-triangle edges.
        soft_kwargs: passed to :func:`soft_rasterize` (faces_per_pixel, blur_radius, sigma, gamma,
            background, znear, zfar, max_pairs, ...).
    Returns:
        RasterOutput; ``face_idx`` indexes faces as numbered by :func:`strand_faces`.
    """
    if strands.dim() != 3 or strands.shape[-1] != 3:
        raise ValueError(f"render_strands: strands must be (N, L, 3), got {tuple(strands.shape)}")
    N, L, _ = strands.shape
    cam = camera_for_size(cam, image_size)
    verts, faces, face_strand, _ = strand_quads(strands, cam, half_width)
    kw = dict(soft_kwargs)
    if features is not None:
        if features.dim() == 3 and features.shape[:2] == (N, L):  # vertex (i L + j) 2 + s reads point i L + j
            kw["features"] = features.reshape(N * L, -1)
            kw["features_on"] = "vertex"
            kw["feature_index"] = torch.div(torch.arange(N * L * 2, device=strands.device), 2, rounding_mode="floor")
        elif features.dim() == 2 and features.shape[0] == N:
            kw["features"] = features
            kw["features_on"] = "face"
            kw["feature_index"] = face_strand
        else:
            raise ValueError(f"render_strands: features must be (N={N}, L={L}, C) or (N={N}, C), "
                             f"got {tuple(features.shape)}")
    if outline:
        kw["inside_edges"] = strand_inside_edges(N, L, device=strands.device)
    return soft_rasterize(verts, faces, cam, image_size, **kw, **_occluder_args(occluder))


@dataclass
class OrientationRender:
    """Hard-rasterised projected orientations of one view.

    channels: (H, W, 4) ``ORIENTATION_CHANNELS``, zero where empty.
    angle: (H, W) theta in [0, pi) radians (``ANGLE_CONVENTION``), 0 where empty.
    mask: (H, W) 1 where a strand covers the pixel centre, else 0 (no gradient).
    depth: (H, W) depth of the visible segment, scene units; -1 where empty.
    face_idx: (H, W) nearest face (numbering of :func:`strand_faces`), -1 where empty.
    """

    channels: torch.Tensor
    angle: torch.Tensor
    mask: torch.Tensor
    depth: torch.Tensor
    face_idx: torch.Tensor


def projected_segment_angles(strands: torch.Tensor, cam: CameraBatch) -> torch.Tensor:
    """(N, L - 1) angle of each segment's screen projection, [0, pi), ``ANGLE_CONVENTION``
    (from image +y towards +x); differentiable except where the projection is a point."""
    uv, _ = cam.project(strands.reshape(-1, 3))
    uv = uv[0].view(strands.shape[0], strands.shape[1], 2)
    d = uv[:, 1:] - uv[:, :-1]
    return torch.remainder(torch.atan2(d[..., 0], d[..., 1]), math.pi)


def orientation_channels(theta: torch.Tensor) -> torch.Tensor:
    """(...,) angles in [0, pi) -> (..., 4) ``ORIENTATION_CHANNELS`` in [0, 1]."""
    c, s = torch.cos(theta), torch.sin(theta)
    return torch.stack([theta / math.pi, c.clamp(min=0.0), s.clamp(min=0.0), (-c).clamp(min=0.0)], -1)


def render_orientations(strands: torch.Tensor, cam: CameraBatch, image_size: tuple[int, int], half_width: float, *,
                        occluder: tuple[torch.Tensor, torch.Tensor] | None = None,
                        max_pairs: int = 1 << 20) -> OrientationRender:
    """Hard-rasterise the ribbons (K = 1, no blur) and read the nearest segment's projected
    orientation at every pixel. Arguments as :func:`render_strands`."""
    N, L, _ = strands.shape
    cam = camera_for_size(cam, image_size)
    verts, faces, face_strand, face_segment = strand_quads(strands, cam, half_width)
    theta_seg = projected_segment_angles(strands, cam)  # (N, L-1)
    theta = theta_seg.reshape(-1)
    feats = torch.cat([theta[:, None], orientation_channels(theta)], 1)  # (N (L-1), 5) per segment
    out = hard_rasterize(verts, faces, cam, image_size, features=feats, features_on="face",
                         feature_index=face_strand * (L - 1) + face_segment, max_pairs=max_pairs,
                         **_occluder_args(occluder))
    return OrientationRender(channels=out.features[..., 1:], angle=out.features[..., 0], mask=out.silhouette,
                             depth=out.depth, face_idx=out.face_idx[..., 0])
