"""Stage I's outputs as dense grids: the contract between ``coarse`` and the rules after it.

A grid file (``hair_sdf.npz``, ``bust_sdf.npz`` in ``results/{subject}/coarse/``) holds

* ``sdf``: (Nx, Ny, Nz) float32 signed distance, metres (negative inside);
* ``bbox_min``, ``bbox_max``: (3,) float64 world-frame corners, metres; sample (i, j, k) sits at
  ``bbox_min + (i, j, k) / (N - 1) * (bbox_max - bbox_min)`` (i along x, j along y, k along z);
* optionally ``orientation``: (Nx, Ny, Nz, 3) float32 unit 3D orientation beta (hair only;
  undirected: beta and -beta are the same orientation).

Whatever backend trained the fields (voxel grid, MLP, or the ground-truth oracle), later stages
read only these files. :class:`SDFGrid` samples them trilinearly in torch (differentiable in the
query points), on any device.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F


@dataclass
class SDFGrid:
    """A signed distance grid (and optional orientation field) in the world frame, metres.

    Attributes:
        sdf: (Nx, Ny, Nz) float32 tensor, metres.
        bbox_min, bbox_max: (3,) float32 tensors, metres.
        orientation: (Nx, Ny, Nz, 3) float32 unit vectors, or None.
    """

    sdf: torch.Tensor
    bbox_min: torch.Tensor
    bbox_max: torch.Tensor
    orientation: torch.Tensor | None = None

    @property
    def device(self) -> torch.device:
        return self.sdf.device

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.sdf.shape)  # type: ignore[return-value]

    @property
    def voxel_size(self) -> torch.Tensor:
        """(3,) spacing of the samples, metres."""
        n = torch.tensor(self.sdf.shape, dtype=self.bbox_min.dtype, device=self.device)
        return (self.bbox_max - self.bbox_min) / (n - 1)

    def to(self, device: torch.device | str) -> "SDFGrid":
        o = self.orientation.to(device) if self.orientation is not None else None
        return SDFGrid(self.sdf.to(device), self.bbox_min.to(device), self.bbox_max.to(device), o)

    def coords(self) -> torch.Tensor:
        """(Nx, Ny, Nz, 3) world positions of the samples, metres."""
        axes = [torch.linspace(float(self.bbox_min[a]), float(self.bbox_max[a]), self.sdf.shape[a], device=self.device)
                for a in range(3)]
        return torch.stack(torch.meshgrid(*axes, indexing="ij"), -1)

    def _normalised(self, points: torch.Tensor) -> torch.Tensor:
        # grid_sample's last coordinate indexes the input's last axis (W): our z; so pass (z, y, x)
        x = (points - self.bbox_min.to(points)) / (self.bbox_max - self.bbox_min).to(points) * 2 - 1
        return x.flip(-1)

    def _sample(self, volume: torch.Tensor, points: torch.Tensor, padding: str) -> torch.Tensor:
        """volume: (C, Nx, Ny, Nz); points (..., 3) -> (..., C)."""
        shape = points.shape[:-1]
        g = self._normalised(points.reshape(1, -1, 1, 1, 3))
        out = F.grid_sample(volume[None].to(points.dtype), g, mode="bilinear", padding_mode=padding, align_corners=True)
        return out[0, :, :, 0, 0].T.reshape(*shape, volume.shape[0])

    def query(self, points: torch.Tensor) -> torch.Tensor:
        """Trilinear SDF at ``points`` (..., 3) world, metres -> (...,) metres. Outside the box the
        value is the border value plus the distance to the box (a lower bound on the true SDF)."""
        d = self._sample(self.sdf[None], points, "border")[..., 0]
        outside = torch.maximum(self.bbox_min.to(points) - points, points - self.bbox_max.to(points)).clamp_min(0)
        return d + outside.norm(dim=-1)

    def beta(self, points: torch.Tensor) -> torch.Tensor:
        """Orientation field at ``points`` (..., 3) -> (..., 3) unit vectors (trilinear, then normalised).
        Raises ValueError when the grid has none."""
        if self.orientation is None:
            raise ValueError("SDFGrid.beta: this grid carries no orientation field")
        v = self._sample(self.orientation.permute(3, 0, 1, 2), points, "border")
        return v / v.norm(dim=-1, keepdim=True).clamp_min(1e-8)


def save_grid(path: str | Path, sdf: np.ndarray, bbox_min: np.ndarray, bbox_max: np.ndarray,
              orientation: np.ndarray | None = None) -> Path:
    """Write a grid file (module docstring), atomically."""
    sdf = np.asarray(sdf, dtype=np.float32)
    if sdf.ndim != 3 or min(sdf.shape) < 2:
        raise ValueError(f"save_grid: sdf must be (Nx, Ny, Nz) with N >= 2, got {sdf.shape}")
    arrays = {"sdf": sdf, "bbox_min": np.asarray(bbox_min, np.float64).reshape(3),
              "bbox_max": np.asarray(bbox_max, np.float64).reshape(3)}
    if orientation is not None:
        o = np.asarray(orientation, dtype=np.float32)
        if o.shape != sdf.shape + (3,):
            raise ValueError(f"save_grid: orientation must be {sdf.shape + (3,)}, got {o.shape}")
        arrays["orientation"] = o
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(path)
    return path


def load_grid(path: str | Path, device: torch.device | str = "cpu") -> SDFGrid:
    """Read a grid file into an :class:`SDFGrid` on ``device``. Raises ValueError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such grid file")
    with np.load(path) as z:
        missing = {"sdf", "bbox_min", "bbox_max"} - set(z.files)
        if missing:
            raise ValueError(f"{path}: missing key(s) {sorted(missing)}")
        sdf = torch.as_tensor(z["sdf"], dtype=torch.float32, device=device)
        lo = torch.as_tensor(z["bbox_min"], dtype=torch.float32, device=device)
        hi = torch.as_tensor(z["bbox_max"], dtype=torch.float32, device=device)
        o = torch.as_tensor(z["orientation"], dtype=torch.float32, device=device) if "orientation" in z.files else None
    if not bool((hi > lo).all()):
        raise ValueError(f"{path}: bbox_max {hi.tolist()} must exceed bbox_min {lo.tolist()}")
    return SDFGrid(sdf, lo, hi, o)
