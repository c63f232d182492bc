"""Clean export: strands trimmed where they run into the bust.

A strand is cut at its first point deeper than ``tolerance`` inside the bust (signed distance
``< -tolerance``, negative inside): the points before it are kept, the rest dropped, so a strand that
grows through the shoulders ends where it enters them. A strand left with fewer than
``min_points`` points (e.g. one that dives into the head right at the root) is dropped. Roots are
the first points (hairlib's convention), so trimming never moves a root.

The bust is given as a signed distance function: Stage I's ``bust_sdf.npz`` grid
(:func:`sdf_from_grid`, trilinear, world frame, metres) or a closed mesh (:func:`sdf_from_mesh`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hairlib.io.strandset import StrandSet

_WHERE = "hairlib.export.clean"
SDF = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class CleanReport:
    """What :func:`trim_inside` did: strands in / kept / trimmed / dropped, points in / kept."""

    strands_in: int
    strands_kept: int
    strands_trimmed: int
    strands_dropped: int
    points_in: int
    points_kept: int

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


def sdf_from_grid(path: str | Path) -> SDF:
    """Signed distance (metres, negative inside) of Stage I's grid file (``hairlib.coarse.grids``)."""
    import torch

    from hairlib.coarse.grids import load_grid

    grid = load_grid(path)

    def f(points: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return grid.query(torch.as_tensor(np.asarray(points, np.float32))).reshape(-1).cpu().numpy()

    return f


def sdf_from_mesh(mesh, samples: int = 200_000, seed: int = 0) -> SDF:
    """Approximate signed distance of a closed (watertight) trimesh: the distance to the nearest of
    ``samples`` surface samples (exact up to their spacing), negative where ``mesh.contains`` (ray
    test, Embree when installed)."""
    from scipy.spatial import cKDTree

    if not mesh.is_watertight:
        raise ValueError(f"{_WHERE}: the bust mesh is not watertight; inside / outside is undefined")
    pts = np.asarray(mesh.sample(samples, seed=seed) if "seed" in mesh.sample.__code__.co_varnames else mesh.sample(samples))
    tree = cKDTree(np.concatenate([pts, np.asarray(mesh.vertices)]))

    def f(points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, np.float64).reshape(-1, 3)
        d = tree.query(p)[0]
        return np.where(mesh.contains(p), -d, d)

    return f


def trim_inside(strands: StrandSet, sdf: SDF, tolerance: float = 0.001, min_points: int = 2) -> tuple[StrandSet, CleanReport]:
    """Trim every strand at its first point deeper than ``tolerance`` (metres) inside the bust.

    Args:
        strands: world frame, metres.
        sdf: (P, 3) -> (P,) signed distance, metres, negative inside.
        tolerance: depth allowed inside before the cut (roots sit on the scalp, at depth about 0).
        min_points: strands shorter than this after the cut are dropped.
    Returns:
        The clean StrandSet (per-point and per-strand attributes kept for what remains) and a report.
    """
    if tolerance < 0 or min_points < 1:
        raise ValueError(f"{_WHERE}: tolerance must be >= 0 and min_points >= 1, got {tolerance}, {min_points}")
    counts = np.asarray(strands.counts, np.int64)
    n, P = len(counts), int(counts.sum())
    d = np.asarray(sdf(strands.points), np.float64).reshape(-1)
    if d.shape != (P,) or not np.isfinite(d).all():
        raise ValueError(f"{_WHERE}: the SDF returned {d.shape} values (need {P} finite ones)")
    deep = d < -tolerance
    sid = np.repeat(np.arange(n), counts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    local = np.arange(P) - starts[sid]
    # first deep point of each strand (counts when none)
    first = np.full(n, np.iinfo(np.int64).max)
    np.minimum.at(first, sid[deep], local[deep])
    new_counts = np.minimum(counts, first)
    keep_strand = new_counts >= min_points
    keep_point = (local < new_counts[sid]) & keep_strand[sid]
    out = _subset(strands, keep_point, keep_strand, new_counts[keep_strand])
    report = CleanReport(strands_in=n, strands_kept=int(keep_strand.sum()),
                         strands_trimmed=int(((new_counts < counts) & keep_strand).sum()),
                         strands_dropped=int((~keep_strand).sum()), points_in=P, points_kept=int(keep_point.sum()))
    return out, report


def _subset(s: StrandSet, keep_point: np.ndarray, keep_strand: np.ndarray, counts: np.ndarray) -> StrandSet:
    """The StrandSet restricted to kept points / strands; attributes per point or per strand follow."""
    P, N = len(keep_point), len(keep_strand)

    def pick(a):
        if a is None:
            return None
        a = np.asarray(a)
        if a.ndim >= 1 and a.shape[0] == P:
            return a[keep_point]
        if a.ndim >= 1 and a.shape[0] == N:
            return a[keep_strand]
        return a

    return StrandSet(np.asarray(s.points)[keep_point], counts.astype(np.int64), pick(s.thickness), pick(s.transparency),
                     pick(s.colors), info=(s.info + " (trimmed at the bust)").strip() if s.info else "trimmed at the bust")
