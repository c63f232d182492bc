"""The in-memory strand container shared by every stage, and arc-length resampling."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class StrandSet:
    """A hairstyle: N polylines of possibly different lengths, packed end to end.

    Attributes:
        points: (P, 3) float32, metres, world frame; strand i occupies
            ``points[offsets[i]:offsets[i] + counts[i]]`` and its first point is the root.
        counts: (N,) int64, points per strand (each >= 1).
        thickness: optional (P,) float32 strand diameter per point, metres.
        transparency: optional (P,) float32 in [0, 1].
        colors: optional (P, 3) float32 linear RGB in [0, 1].
    """

    points: np.ndarray
    counts: np.ndarray
    thickness: np.ndarray | None = None
    transparency: np.ndarray | None = None
    colors: np.ndarray | None = None
    info: str = field(default="")

    def __post_init__(self) -> None:
        self.points = np.ascontiguousarray(self.points, dtype=np.float32).reshape(-1, 3)
        self.counts = np.ascontiguousarray(self.counts, dtype=np.int64).reshape(-1)
        if self.counts.size and self.counts.min() < 1:
            raise ValueError(f"StrandSet: every strand needs at least one point, got min count {self.counts.min()}")
        if int(self.counts.sum()) != len(self.points):
            raise ValueError(
                f"StrandSet: counts sum to {int(self.counts.sum())} but there are {len(self.points)} points"
            )
        for name, width in (("thickness", 1), ("transparency", 1), ("colors", 3)):
            arr = getattr(self, name)
            if arr is None:
                continue
            arr = np.ascontiguousarray(arr, dtype=np.float32)
            arr = arr.reshape(-1) if width == 1 else arr.reshape(-1, width)
            if len(arr) != len(self.points):
                raise ValueError(f"StrandSet: {name} has {len(arr)} rows for {len(self.points)} points")
            setattr(self, name, arr)

    @property
    def num_strands(self) -> int:
        return int(self.counts.size)

    @property
    def offsets(self) -> np.ndarray:
        """(N,) int64 index of each strand's root in ``points``."""
        return np.concatenate([[0], np.cumsum(self.counts)[:-1]]).astype(np.int64) if self.counts.size else self.counts

    @property
    def roots(self) -> np.ndarray:
        """(N, 3) float32 root positions, metres."""
        return self.points[self.offsets]

    def strand(self, i: int) -> np.ndarray:
        """(counts[i], 3) points of strand i."""
        o = int(self.offsets[i])
        return self.points[o : o + int(self.counts[i])]

    def split(self) -> list[np.ndarray]:
        """The strands as a list of (n_i, 3) arrays."""
        return np.split(self.points, np.cumsum(self.counts)[:-1]) if self.counts.size else []

    @property
    def is_uniform(self) -> bool:
        return self.counts.size > 0 and bool(np.all(self.counts == self.counts[0]))

    def as_array(self) -> np.ndarray:
        """(N, L, 3) view when every strand has the same number of points L."""
        if not self.is_uniform:
            raise ValueError("StrandSet.as_array: strands have different point counts; resample first")
        return self.points.reshape(self.num_strands, int(self.counts[0]), 3)

    @classmethod
    def from_array(cls, strands: np.ndarray, **kw) -> "StrandSet":
        """Build from an (N, L, 3) array of metres."""
        strands = np.asarray(strands, dtype=np.float32)
        if strands.ndim != 3 or strands.shape[-1] != 3:
            raise ValueError(f"StrandSet.from_array: expected (N, L, 3), got {strands.shape}")
        n, l, _ = strands.shape
        return cls(points=strands.reshape(-1, 3), counts=np.full(n, l, dtype=np.int64), **kw)

    @classmethod
    def from_list(cls, strands: list[np.ndarray], **kw) -> "StrandSet":
        if not strands:
            return cls(points=np.zeros((0, 3), np.float32), counts=np.zeros(0, np.int64), **kw)
        return cls(points=np.concatenate(strands, 0), counts=np.array([len(s) for s in strands]), **kw)

    def subset(self, idx: np.ndarray) -> "StrandSet":
        """The strands with the given indices (attributes kept)."""
        idx = np.asarray(idx, dtype=np.int64)
        offs = self.offsets
        sel = np.concatenate([np.arange(offs[i], offs[i] + self.counts[i]) for i in idx]) if idx.size else np.zeros(0, np.int64)
        pick = lambda a: None if a is None else a[sel]  # noqa: E731
        return StrandSet(self.points[sel], self.counts[idx], pick(self.thickness), pick(self.transparency), pick(self.colors), self.info)


def resample_polyline(points: np.ndarray, num_points: int) -> np.ndarray:
    """Resample one polyline to ``num_points`` points equally spaced in arc length.

    Args:
        points: (n, 3) polyline, n >= 1.
        num_points: L >= 2.
    Returns:
        (L, 3) float32; first and last points are kept exactly. A strand of one point, or of
        zero length, becomes L copies of its root.
    """
    points = np.asarray(points, dtype=np.float64)
    if num_points < 2:
        raise ValueError(f"resample_polyline: num_points must be >= 2, got {num_points}")
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if len(points) == 1 or s[-1] <= 0:
        return np.repeat(points[:1], num_points, 0).astype(np.float32)
    keep = np.concatenate([[True], seg > 0])  # drop repeated points so s is strictly increasing
    s, p = s[keep], points[keep]
    target = np.linspace(0.0, s[-1], num_points)
    out = np.stack([np.interp(target, s, p[:, k]) for k in range(3)], axis=1)
    return out.astype(np.float32)


def resample_strands(strands: StrandSet, num_points: int = 100) -> StrandSet:
    """Arc-length resampling of every strand to ``num_points`` points (roots kept).

    Per-point attributes are dropped (they no longer align with the new points).
    """
    if num_points < 2:
        raise ValueError(f"resample_strands: num_points must be >= 2, got {num_points}")
    if strands.num_strands == 0:
        return StrandSet(np.zeros((0, 3), np.float32), np.zeros(0, np.int64), info=strands.info)
    if strands.is_uniform and int(strands.counts[0]) > 1:
        arr = strands.as_array().astype(np.float64)
        return StrandSet.from_array(_resample_uniform(arr, num_points), info=strands.info)
    out = np.stack([resample_polyline(s, num_points) for s in strands.split()])
    return StrandSet.from_array(out, info=strands.info)


def _resample_uniform(arr: np.ndarray, num_points: int) -> np.ndarray:
    """Vectorised arc-length resampling of (N, n, 3) strands to (N, L, 3)."""
    n_str, n, _ = arr.shape
    seg = np.linalg.norm(np.diff(arr, axis=1), axis=2)  # (N, n-1)
    s = np.concatenate([np.zeros((n_str, 1)), np.cumsum(seg, axis=1)], axis=1)  # (N, n)
    total = s[:, -1:]
    target = np.linspace(0.0, 1.0, num_points)[None, :] * total  # (N, L)
    # index of the segment that holds each target arc length: one global searchsorted over
    # strand-offset arc lengths (strand i lives in [2i, 2i + 1] after normalising by its length)
    safe = np.where(total > 0, total, 1.0)
    base = 2.0 * np.arange(n_str, dtype=np.float64)[:, None]
    flat_s = (s / safe + base).ravel()
    flat_t = (target / safe + base).ravel()
    idx = np.searchsorted(flat_s, flat_t, side="right").reshape(n_str, num_points) - 1
    idx = np.clip(idx - (np.arange(n_str) * n)[:, None], 0, n - 2)
    flat = (idx + n * np.arange(n_str)[:, None]).ravel()  # rows of the (N*n, ...) flattened arrays
    s_flat, a_flat = s.ravel(), arr.reshape(-1, 3)
    s0, s1 = s_flat[flat].reshape(idx.shape), s_flat[flat + 1].reshape(idx.shape)
    w = np.where(s1 > s0, (target - s0) / np.where(s1 > s0, s1 - s0, 1.0), 0.0)[..., None]
    p0 = a_flat[flat].reshape(n_str, num_points, 3)
    out = p0 + w * (a_flat[flat + 1].reshape(n_str, num_points, 3) - p0)
    out[:, -1] = np.where(total > 0, arr[:, -1], arr[:, 0])
    return out.astype(np.float32)
