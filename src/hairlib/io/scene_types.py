"""The typed multi-view scene every stage reads (see docs/formats.md for the on-disk layout)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class Camera:
    """A pinhole camera in the OpenCV convention.

    x_cam = R @ X_world + t (metres), pixel (u, v) = (K @ x_cam)[:2] / z; x right, y down,
    z forward; pixel centres at integer coordinates; (0, 0) is the centre of the top-left pixel.

    Attributes:
        K: (3, 3) float64 intrinsics, pixels.
        R: (3, 3) float64 world-to-camera rotation (det +1).
        t: (3,) float64 world-to-camera translation, metres.
        width, height: image size in pixels.
    """

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    width: int
    height: int

    @property
    def center(self) -> np.ndarray:
        """(3,) camera centre in world coordinates, metres."""
        return -self.R.T @ self.t

    @property
    def P(self) -> np.ndarray:
        """(3, 4) projection matrix K [R | t]."""
        return self.K @ np.concatenate([self.R, self.t[:, None]], axis=1)

    def project(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project world points.

        Args:
            X: (..., 3) world points, metres.
        Returns:
            uv: (..., 2) pixel coordinates; z: (...,) depth along the optical axis, metres.
        """
        x = np.asarray(X, dtype=np.float64) @ self.R.T + self.t
        z = x[..., 2]
        uvw = x @ self.K.T
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = uvw[..., :2] / uvw[..., 2:3]
        return uv, z


@dataclass
class Scene:
    """A calibrated multi-view scene in metres.

    Attributes:
        names: view names, e.g. "000", in order.
        cameras: one Camera per view.
        image_paths: one RGB image file per view.
        hair_mask_paths / bust_mask_paths: one mask file per view, or None when absent.
        scale_mat: (4, 4) NeuS normalisation, X_world = scale_mat @ X_unit_sphere (homogeneous);
            the unit sphere holds the region of interest (the head and hair).
        gt_strands: optional path of ground-truth strands (any strand format).
        gt_bust: optional path of the ground-truth bust mesh (OBJ, metres).
        root: the folder the scene was read from.
        meta: free-form extras (e.g. H3DS landmarks and regions).
    """

    names: list[str]
    cameras: list[Camera]
    image_paths: list[Path]
    hair_mask_paths: list[Path] | None = None
    bust_mask_paths: list[Path] | None = None
    scale_mat: np.ndarray = field(default_factory=lambda: np.eye(4))
    gt_strands: Path | None = None
    gt_bust: Path | None = None
    root: Path | None = None
    meta: dict = field(default_factory=dict)

    @property
    def num_views(self) -> int:
        return len(self.names)
