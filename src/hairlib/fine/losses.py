"""Stage II losses (paper Sec. 3.4, supplement "Fine strand-based reconstruction").

Strands p (N, L, 3) are world metres; the losses measure lengths in unit-sphere units (divided by
``unit`` = the radius of the scene's NeuS bounding sphere, in metres), as the official code does, so
the supplement's weights and the orientation threshold keep their meaning.

* L_vol = mean_{i, l >= 2} relu(f_hair(p_i^l))^2  (the official code averages, the paper sums);
* L_chm = mean_k ||x_k - p_k||^2, x_k K points of the visible surface S, p_k the nearest strand point
  (chosen without gradients by a KD-tree, the distance then recomputed differentiably);
* L_orient = mean_m (1 - |b_m . beta(p_m)|) over the strand points p_m (all but the last) whose
  squared distance to S is at most ``threshold`` (0.001 unit-sphere units^2 in the official code),
  b_m the unit direction of segment m;
* L_prior: :func:`hairlib.prior.edm.prior_loss` on random 32 x 32 sub-samplings of Z_geom;
* L_len (ours, not in the paper) = mean_i relu(l_i - l_max)^2, l_i the length of strand i and l_max
  the longest plausible strand of the subject's hair volume (:func:`plausible_max_length`): L_chm
  rewards long strands that sweep more of S, and at preview scale nothing in the paper's terms stops
  them (curly subject: fitted strands 0.36 m long against 0.07 m true,
  benchmarks/reports/make_run_preview_fc1ec0c/fine_diagnosis.json).
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

from hairlib.coarse.grids import SDFGrid


def loss_vol(strands: torch.Tensor, f_hair: SDFGrid, unit: float) -> torch.Tensor:
    """L_vol of (N, L, 3) metre strands against the hair SDF grid (metres)."""
    sdf = f_hair.query(strands[:, 1:]) / unit
    return torch.relu(sdf).pow(2).mean()


#: KD-tree build options. The sliding-midpoint tree (``balanced_tree=False``) answers queries on
#: strand points (dense along curves, empty between them) about 9x faster than the median-split
#: default: 0.095 s against 0.87 s for 10k surface points against 188k strand points of a preview
#: iteration (benchmarks/reports/fine_iteration_preview.md).
_TREE = dict(balanced_tree=False, compact_nodes=False)


def _workers() -> int:
    """KD-tree query workers: torch's CPU threads, i.e. the rule's ``threads`` (hairlib.device's policy).
    The queries run while torch's threads idle; their answers do not depend on the count."""
    return max(1, int(torch.get_num_threads()))


def nearest_indices(queries: np.ndarray, points: np.ndarray, workers: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Nearest of (P, 3) ``points`` to each (K, 3) query: (distances (K,), indices (K,)); ``workers``
    None: torch's thread count."""
    d, i = cKDTree(points, **_TREE).query(queries, workers=_workers() if workers is None else int(workers))
    return d, i


def loss_chamfer(surface_points: torch.Tensor, strands: torch.Tensor, unit: float) -> torch.Tensor:
    """One-way Chamfer L_chm from (K, 3) points of S to the strand points (N, L, 3), all metres.

    The root (point 1) is excluded as in the official code."""
    pts = strands[:, 1:].reshape(-1, 3)
    _, idx = nearest_indices(surface_points.detach().cpu().numpy(), pts.detach().cpu().numpy())
    nearest = pts[torch.as_tensor(idx, device=pts.device)]
    return ((surface_points.to(pts) - nearest) / unit).pow(2).sum(-1).mean()


class SurfaceIndex:
    """A KD-tree over all points of S (metres), for the orientation loss's proximity test."""

    def __init__(self, points: np.ndarray) -> None:
        self.points = np.asarray(points, np.float64)
        if self.points.ndim != 2 or self.points.shape[1] != 3 or len(self.points) == 0:
            raise ValueError(f"fine/losses.py: surface points must be (K, 3), K > 0, got {self.points.shape}")
        self.tree = cKDTree(self.points, **_TREE)

    def sq_distance(self, points: np.ndarray, upper_bound: float | None = None) -> np.ndarray:
        """Squared distance (metres^2) of (..., 3) metre points to S, flattened to (P,); with
        ``upper_bound`` (metres) points farther than it get inf (the KD-tree then stops its search early:
        0.24 s against 1.8 s for the 188k strand points of a preview iteration)."""
        q = np.asarray(points, np.float64).reshape(-1, 3)
        if upper_bound is None:
            return self.tree.query(q, workers=_workers())[0] ** 2
        # a hair beyond the bound, so that points at exactly the bound are still found (the query's test is strict)
        return self.tree.query(q, distance_upper_bound=float(upper_bound) * (1 + 1e-6) + 1e-12,
                               workers=_workers())[0] ** 2


def loss_orient(strands: torch.Tensor, f_hair: SDFGrid, surface: SurfaceIndex, unit: float,
                threshold: float) -> tuple[torch.Tensor, int]:
    """L_orient and the number M of strand points in it (0 gives a zero loss with a graph)."""
    p = strands[:, :-1].reshape(-1, 3)
    seg = (strands[:, 1:] - strands[:, :-1]).reshape(-1, 3)
    bound = float(np.sqrt(threshold)) * unit  # the threshold as a distance in metres
    near = surface.sq_distance(p.detach().cpu().numpy(), bound) / unit ** 2 <= threshold
    idx = torch.as_tensor(np.flatnonzero(near), device=p.device)
    if len(idx) == 0:
        return strands.sum() * 0.0, 0
    b = seg[idx] / seg[idx].norm(dim=-1, keepdim=True).clamp_min(1e-12)
    beta = f_hair.beta(p[idx].detach())
    return (1.0 - (b * beta).sum(-1).abs()).mean(), int(len(idx))


def hair_extent(f_hair: SDFGrid, roots: np.ndarray, quantile: float) -> float:
    """Distance (metres) from the scalp within which ``quantile`` of the hair volume lies: the
    ``quantile``-th quantile, over the samples of ``f_hair`` inside the hair (f_hair < 0), of the
    distance to the nearest of the (M, 3) metre scalp ``roots``. A quantile below 1 ignores floaters
    of Stage I's volume far from the head."""
    inside = f_hair.coords()[f_hair.sdf < 0].detach().cpu().numpy()
    if len(inside) == 0:
        raise ValueError("fine/losses.py: f_hair has no sample inside the hair (f_hair < 0)")
    d, _ = cKDTree(np.asarray(roots, np.float64), **_TREE).query(inside)
    return float(np.quantile(d, quantile))


def plausible_max_length(f_hair: SDFGrid, roots: np.ndarray, factor: float, quantile: float) -> float:
    """l_max = ``factor`` x :func:`hair_extent` (metres): the longest strand the volume makes plausible.

    A strand that hangs or curls runs longer than the straight distance from its root to where it
    ends; on our synthetic subjects the longest ground-truth strand is 2.2x the 0.9-quantile extent
    (curly short: 0.098 m against 0.044 m; straight medium: 0.244 m against 0.117 m)."""
    return float(factor) * hair_extent(f_hair, roots, quantile)


def loss_length(strands: torch.Tensor, max_length: float, unit: float) -> torch.Tensor:
    """L_len of (N, L, 3) metre strands: mean relu(length - ``max_length``)^2, unit-sphere units."""
    length = (strands[:, 1:] - strands[:, :-1]).norm(dim=-1).sum(-1)
    return (torch.relu(length - float(max_length)) / unit).pow(2).mean()


def loss_code(z: torch.Tensor) -> torch.Tensor:
    """L_code of (N, C) strand-VAE codes: mean ||z||^2 / C (the VAE's N(0, I) prior, up to a constant)."""
    if z.ndim != 2 or len(z) == 0:
        raise ValueError(f"fine/losses.py: L_code needs (N, C) codes with N >= 1, got {tuple(z.shape)}")
    return z.pow(2).mean()


def loss_prior(D, Z_geom: torch.Tensor, mask, num_samples: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """L_prior on ``num_samples`` random sub-samplings of Z_geom (64, R, R) to 32 x 32 (factor R / 32)."""
    from hairlib.prior.edm import prior_loss

    R = int(Z_geom.shape[-1])
    if R % 32:
        raise ValueError(f"fine/losses.py: L_prior needs a texture size divisible by 32, got {R}")
    return prior_loss(D, Z_geom, mask, generator=generator, num_samples=int(num_samples), factor=R // 32)
