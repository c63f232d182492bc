"""A batch of pinhole cameras in torch, in the OpenCV convention used everywhere inside hairlib.

x_cam = R X_world + t; (u, v, 1) ~ K x_cam; x right, y down, z forward; pixel centres at
integer coordinates, (0, 0) the centre of the top-left pixel (row 0, column 0), u the column and
v the row. World units are those of the scene (metres after the metric frame is applied).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch

from hairlib.io.scene_types import Camera


@dataclass
class CameraBatch:
    """B cameras as tensors on one device.

    Attributes:
        K: (B, 3, 3) intrinsics, pixels.
        R: (B, 3, 3) world-to-camera rotations.
        t: (B, 3) world-to-camera translations, scene units.
        width, height: (B,) int64 image sizes in pixels.
    """

    K: torch.Tensor
    R: torch.Tensor
    t: torch.Tensor
    width: torch.Tensor
    height: torch.Tensor

    @classmethod
    def from_cameras(cls, cameras: Sequence[Camera], device: torch.device | str | None = None,
                     dtype: torch.dtype = torch.float32) -> "CameraBatch":
        """Stack :class:`hairlib.io.scene_types.Camera` objects (numpy, float64) into a batch."""
        if len(cameras) == 0:
            raise ValueError("CameraBatch.from_cameras: no cameras given")
        K = torch.as_tensor(np.stack([c.K for c in cameras]), dtype=dtype, device=device)
        R = torch.as_tensor(np.stack([c.R for c in cameras]), dtype=dtype, device=device)
        t = torch.as_tensor(np.stack([np.asarray(c.t).reshape(3) for c in cameras]), dtype=dtype, device=device)
        w = torch.as_tensor([int(c.width) for c in cameras], dtype=torch.int64, device=device)
        h = torch.as_tensor([int(c.height) for c in cameras], dtype=torch.int64, device=device)
        return cls(K, R, t, w, h)

    def to_cameras(self) -> list[Camera]:
        """Back to numpy :class:`Camera` objects (float64)."""
        K, R, t = (x.detach().double().cpu().numpy() for x in (self.K, self.R, self.t))
        return [Camera(K[i], R[i], t[i], int(self.width[i]), int(self.height[i])) for i in range(len(self))]

    def __len__(self) -> int:
        return int(self.K.shape[0])

    def __getitem__(self, idx) -> "CameraBatch":
        """A sub-batch (int, slice, list or index tensor); an int keeps the batch dimension."""
        if isinstance(idx, int):
            idx = [idx]
        return CameraBatch(self.K[idx], self.R[idx], self.t[idx], self.width[idx], self.height[idx])

    def to(self, device: torch.device | str | None = None, dtype: torch.dtype | None = None) -> "CameraBatch":
        """A copy on ``device`` (float tensors cast to ``dtype`` when given)."""
        f = (lambda x: x.to(device=device, dtype=dtype)) if dtype is not None else (lambda x: x.to(device))
        return CameraBatch(f(self.K), f(self.R), f(self.t), self.width.to(device), self.height.to(device))

    @property
    def device(self) -> torch.device:
        return self.K.device

    @property
    def centers(self) -> torch.Tensor:
        """(B, 3) camera centres in world coordinates: C = -R^T t."""
        return -torch.einsum("bji,bj->bi", self.R, self.t)

    def world_to_camera(self, X: torch.Tensor) -> torch.Tensor:
        """(B, N, 3) or (N, 3) world points -> (B, N, 3) camera-frame points (OpenCV)."""
        if X.dim() == 2:
            X = X.unsqueeze(0).expand(len(self), -1, -1)
        return torch.einsum("bij,bnj->bni", self.R, X) + self.t[:, None, :]

    def project(self, X: torch.Tensor, eps: float = 1e-9) -> tuple[torch.Tensor, torch.Tensor]:
        """Project world points into every camera.

        Args:
            X: (B, N, 3) per-camera points or (N, 3) points shared by all cameras, world frame.
        Returns:
            uv: (B, N, 2) pixel coordinates (u column, v row; integer = pixel centre);
            z: (B, N) depth along the optical axis (scene units; <= 0 behind the camera).
        """
        x = self.world_to_camera(X)
        z = x[..., 2]
        uvw = torch.einsum("bij,bnj->bni", self.K, x)
        zs = torch.where(z.abs() < eps, torch.full_like(z, eps), uvw[..., 2])
        return uvw[..., :2] / zs[..., None], z

    def unproject(self, uv: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        """Pixels at depths back to world points.

        Args:
            uv: (B, N, 2) pixel coordinates; depth: (B, N) depth along the optical axis.
        Returns:
            (B, N, 3) world points.
        """
        ones = torch.ones_like(uv[..., :1])
        rays_cam = torch.einsum("bij,bnj->bni", torch.linalg.inv(self.K), torch.cat([uv, ones], -1))
        x_cam = rays_cam * depth[..., None]
        return torch.einsum("bji,bnj->bni", self.R, x_cam - self.t[:, None, :])

    def pixel_grid(self, idx: int, stride: int = 1) -> torch.Tensor:
        """(H', W', 2) pixel-centre coordinates (u, v) of view ``idx`` every ``stride`` pixels."""
        w, h = int(self.width[idx]), int(self.height[idx])
        v, u = torch.meshgrid(torch.arange(0, h, stride, device=self.device, dtype=self.K.dtype),
                              torch.arange(0, w, stride, device=self.device, dtype=self.K.dtype), indexing="ij")
        return torch.stack([u, v], -1)
