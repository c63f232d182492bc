"""Similarity transforms Sim(3), X' = s R X + t, and their least-squares estimate (Umeyama 1991).

:class:`Sim3` holds (s, R, t) as numpy arrays or as torch tensors (the same code serves both:
only ``@``, ``*``, ``+`` and ``.T`` on 2-D arrays are used); :func:`umeyama` estimates one from
point pairs in numpy, :func:`umeyama_torch` in torch (differentiable through the SVD).

Frames: a Sim3 maps points of a *source* frame to a *target* frame; ``a.compose(b)`` applies
``b`` first (``a.compose(b).apply(X) == a.apply(b.apply(X))``). Units: ``t`` is in target units;
``s`` is target units per source unit (so the scale of a Sim(3) from SfM units to metres is the
factor ``sfm_to_metres``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Sim3:
    """X_target = s R X_source + t.

    Attributes:
        s: scale (> 0), a float (numpy) or a 0-d tensor (torch).
        R: (3, 3) rotation (det +1).
        t: (3,) translation, target units.
    """

    s: Any
    R: Any
    t: Any

    @classmethod
    def identity(cls) -> "Sim3":
        return cls(1.0, np.eye(3), np.zeros(3))

    @classmethod
    def from_matrix(cls, M: np.ndarray) -> "Sim3":
        """From a (4, 4) numpy matrix [[s R, t], [0, 1]] (s from the determinant of its 3x3 block)."""
        M = np.asarray(M, dtype=np.float64)
        if M.shape != (4, 4):
            raise ValueError(f"Sim3.from_matrix: expected a (4, 4) matrix, got {M.shape}")
        A = M[:3, :3]
        det = float(np.linalg.det(A))
        if not det > 0:
            raise ValueError(f"Sim3.from_matrix: the 3x3 block has determinant {det}; not a similarity")
        s = det ** (1.0 / 3.0)
        return cls(s, A / s, M[:3, 3].copy())

    def matrix(self) -> np.ndarray:
        """(4, 4) float64 numpy matrix [[s R, t], [0, 1]] (numpy Sim3 only)."""
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = float(self.s) * np.asarray(self.R), np.asarray(self.t)
        return M

    def apply(self, X):
        """(..., 3) source points -> (..., 3) target points."""
        return self.s * (X @ self.R.T) + self.t

    def apply_vectors(self, V):
        """(..., 3) directions: rotated only (no scale, no translation)."""
        return V @ self.R.T

    def inverse(self) -> "Sim3":
        """X_source = (1 / s) R^T (X_target - t)."""
        Rt = self.R.T
        return Sim3(1.0 / self.s, Rt, -(Rt @ self.t) / self.s)

    def compose(self, other: "Sim3") -> "Sim3":
        """``self`` after ``other``: X -> self.apply(other.apply(X))."""
        return Sim3(self.s * other.s, self.R @ other.R, self.s * (self.R @ other.t) + self.t)

    def to_json(self) -> dict:
        """JSON-ready dict (numpy Sim3): s, R (3x3 list), t (3 list)."""
        return {"s": float(self.s), "R": np.asarray(self.R).tolist(), "t": np.asarray(self.t).tolist()}


def umeyama(src: np.ndarray, dst: np.ndarray) -> Sim3:
    """Least-squares similarity dst ~ s R src + t (Umeyama 1991, with the reflection fix).

    Args:
        src, dst: (N, 3) corresponding points, N >= 3 not all collinear.
    Returns:
        the :class:`Sim3` (numpy, float64) mapping ``src`` onto ``dst``.
    Raises:
        ValueError: shapes differ, fewer than 3 points, non-finite values, or all ``src`` equal.
    """
    a0, b0 = np.asarray(src, dtype=np.float64), np.asarray(dst, dtype=np.float64)
    if a0.shape != b0.shape or a0.ndim != 2 or a0.shape[1] != 3 or len(a0) < 3:
        raise ValueError(f"geometry/similarity.py umeyama: need two (N, 3) arrays with N >= 3, got {a0.shape}, {b0.shape}")
    if not (np.all(np.isfinite(a0)) and np.all(np.isfinite(b0))):
        raise ValueError("geometry/similarity.py umeyama: non-finite points")
    ms, md = a0.mean(0), b0.mean(0)
    a, b = a0 - ms, b0 - md
    var = float((a**2).sum(1).mean())
    if var <= 0:
        raise ValueError("geometry/similarity.py umeyama: all source points coincide")
    U, S, Vt = np.linalg.svd(b.T @ a / len(a0))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0])
    R = U @ D @ Vt
    s = float(np.trace(np.diag(S) @ D) / var)
    return Sim3(s, R, md - s * R @ ms)


def umeyama_torch(src, dst, weights=None) -> Sim3:
    """Torch Umeyama: dst ~ s R src + t for (N, 3) tensors, optionally weighted by (N,) ``weights``
    (>= 0). Differentiable (through ``torch.linalg.svd``); returns a torch :class:`Sim3` on the
    inputs' device and dtype."""
    import torch

    if src.shape != dst.shape or src.dim() != 2 or src.shape[1] != 3 or src.shape[0] < 3:
        raise ValueError(f"geometry/similarity.py umeyama_torch: need two (N, 3) tensors with N >= 3, "
                         f"got {tuple(src.shape)}, {tuple(dst.shape)}")
    w = torch.ones(src.shape[0], dtype=src.dtype, device=src.device) if weights is None else weights.to(src)
    w = w / w.sum()
    ms, md = (w[:, None] * src).sum(0), (w[:, None] * dst).sum(0)
    a, b = src - ms, dst - md
    cov = (w[:, None, None] * (b[:, :, None] * a[:, None, :])).sum(0)
    U, S, Vt = torch.linalg.svd(cov)
    d = torch.sign(torch.linalg.det(U @ Vt))
    d = torch.where(d == 0, torch.ones_like(d), d)
    D = torch.diag(torch.stack([torch.ones_like(d), torch.ones_like(d), d]))
    R = U @ D @ Vt
    s = (S * torch.diagonal(D)).sum() / (w * (a**2).sum(1)).sum()
    return Sim3(s, R, md - s * (R @ ms))


def rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Angle in degrees of the relative rotation Ra Rb^T (numpy (3, 3) rotations)."""
    c = (np.trace(np.asarray(Ra) @ np.asarray(Rb).T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def align_cameras(cameras, true_cameras) -> tuple[Sim3, dict]:
    """Sim(3) from one camera set's world to another's, X_true = s R X + t, by Umeyama on the
    camera centres, and the residuals.

    Args:
        cameras, true_cameras: N >= 3 :class:`hairlib.io.scene_types.Camera` of the same frames.
    Returns:
        (sim, errors): errors holds the median / max camera-centre distance after alignment (true
        units) and the median rotation error in degrees (of R_i R_sim^T against the true R_i).
    """
    if len(cameras) != len(true_cameras) or len(cameras) < 3:
        raise ValueError(f"geometry/similarity.py align_cameras: need >= 3 camera pairs, got {len(cameras)} "
                         f"and {len(true_cameras)}")
    C = np.stack([c.center for c in cameras])
    Ct = np.stack([c.center for c in true_cameras])
    sim = umeyama(C, Ct)
    err = np.linalg.norm(sim.apply(C) - Ct, axis=1)
    # a camera of the aligned world has rotation R_i R_sim^T
    rot = [rotation_angle_deg(np.asarray(a.R) @ sim.R.T, np.asarray(b.R)) for a, b in zip(cameras, true_cameras)]
    return sim, {"centre_error_median": float(np.median(err)), "centre_error_max": float(err.max()),
                 "rotation_error_median_deg": float(np.median(rot))}
