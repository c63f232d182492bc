"""Strand precision / recall / F-score and Chamfer distance against ground-truth strands.

The protocol of the paper's Table 1 (Neural Haircut, Sec. 5 and the supplement's "Evaluation
protocol"), taken from Nam et al. 2019 as used by Neural Strands:

* both hairstyles are resampled to ``num_points`` (100) points per strand by arc length;
  a side with more than ``max_strands`` (50,000) strands is reduced to a random subset of
  that many strands, drawn with ``numpy.random.default_rng([seed, side])`` (side 0 = pred,
  1 = gt), so the figures are reproducible;
* every point carries an undirected unit tangent ``t`` (central differences along its strand,
  one-sided at the root and the tip; a zero-length difference gives ``t = 0``, which never
  passes an angle test below 90 deg);
* a predicted point ``p`` is *correct* at threshold ``(d, a)`` when one ground-truth point ``q``
  satisfies both ``|p - q| <= d`` and ``angle(t_p, t_q) < a``, the angle between lines,
  ``arccos |t_p . t_q|`` in [0, 90] deg -- the *same* ``q`` for both conditions;
* precision P = share of correct predicted points, recall R = the same test from the
  ground truth to the prediction, F = 2PR / (P + R) (0 when P = R = 0); all in percent.

The test is exact. A KD-tree on the target points answers the k nearest neighbours within
``max d``; a query point is decided for a threshold as soon as one of its k neighbours passes
both conditions (positive) or the k-th neighbour lies beyond ``d`` (negative: every candidate
was seen). Undecided points are queried again with k doubled up to ``k_cap``, and the last few
by ``query_ball_point``. The same pass gives the nearest-neighbour distances of the Chamfer
distance. All positions are in metres (world frame of the two inputs, which must agree);
thresholds and reported distances are in mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from hairlib.io.strandset import StrandSet, resample_strands

_WHERE = "hairlib.metrics.strands"
TIDY_COLUMNS: tuple[str, ...] = (
    "subject", "method", "d_mm", "a_deg", "precision", "recall", "fscore",
    "chamfer_pred_to_gt_mm", "chamfer_gt_to_pred_mm", "chamfer_mm",
)
METRIC_COLUMNS: tuple[str, ...] = ("d_mm", "a_deg", "precision", "recall", "fscore")
_CHUNK = 1 << 18  # query points per KD-tree call: bounds memory to ~100 MB at k = 8


@dataclass
class StrandMetricConfig:
    """Settings of the strand metrics."""

    num_points: int = 100
    """Points per strand after arc-length resampling (both sides)."""
    thresholds: tuple[tuple[float, float], ...] = ((2.0, 20.0), (3.0, 30.0), (4.0, 40.0))
    """(distance in mm, angle in degrees) pairs, one output row each."""
    max_strands: int | None = 50000
    """A side with more strands is reduced to this many, drawn at random with ``seed``; None keeps all."""
    seed: int = 0
    """Seed of the strand subset (``default_rng([seed, 0])`` for pred, ``[seed, 1]`` for gt)."""

    def validate(self) -> None:
        if int(self.num_points) < 2:
            raise ValueError(f"{_WHERE}: StrandMetricConfig.num_points must be >= 2, got {self.num_points}")
        if len(self.thresholds) == 0:
            raise ValueError(f"{_WHERE}: StrandMetricConfig.thresholds is empty")
        for d, a in self.thresholds:
            if not (np.isfinite(d) and d > 0):
                raise ValueError(f"{_WHERE}: threshold distance must be a positive number of mm, got {d!r}")
            if not (0 < a <= 90):
                raise ValueError(f"{_WHERE}: threshold angle must lie in (0, 90] deg, got {a!r}")
        if self.max_strands is not None and int(self.max_strands) < 1:
            raise ValueError(f"{_WHERE}: StrandMetricConfig.max_strands must be >= 1 or None, got {self.max_strands}")


def point_tangents(strands: np.ndarray) -> np.ndarray:
    """Undirected unit tangents of uniform strands.

    Args:
        strands: (N, L, 3) points, metres, L >= 2.
    Returns:
        (N, L, 3) float64 unit tangents: central differences ``p[i+1] - p[i-1]`` inside,
        ``p[1] - p[0]`` at the root and ``p[L-1] - p[L-2]`` at the tip; zero where the difference is zero.
    """
    p = np.asarray(strands, dtype=np.float64)
    if p.ndim != 3 or p.shape[1] < 2 or p.shape[2] != 3:
        raise ValueError(f"{_WHERE}: point_tangents expects (N, L >= 2, 3), got {p.shape}")
    t = np.empty_like(p)
    t[:, 1:-1] = p[:, 2:] - p[:, :-2]
    t[:, 0] = p[:, 1] - p[:, 0]
    t[:, -1] = p[:, -1] - p[:, -2]
    n = np.linalg.norm(t, axis=-1, keepdims=True)
    return np.divide(t, n, out=np.zeros_like(t), where=n > 0)


def _decide(dist: np.ndarray, cos: np.ndarray, d_m: np.ndarray, cos_a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, k) sorted neighbour distances and |cos| -> (n, T) positive, (n, T) decided."""
    ok = (dist[:, :, None] <= d_m) & (cos[:, :, None] > cos_a)  # (n, k, T)
    pos = ok.any(axis=1)
    decided = pos | (dist[:, -1:] > d_m)  # k-th neighbour beyond d: every candidate was seen
    return pos, decided


def correct_points(
    query_points: np.ndarray,
    query_tangents: np.ndarray,
    target_points: np.ndarray,
    target_tangents: np.ndarray,
    thresholds: tuple[tuple[float, float], ...],
    k0: int = 8,
    k_cap: int = 64,
    tree: cKDTree | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact per-point correctness test and nearest-neighbour distance.

    Args:
        query_points: (n, 3) metres. query_tangents: (n, 3) undirected unit tangents.
        target_points: (m, 3) metres, same frame. target_tangents: (m, 3).
        thresholds: T pairs (d in mm, a in deg).
        k0: first number of neighbours asked for; doubled for undecided points up to k_cap,
            beyond which ``query_ball_point`` settles the rest.
        tree: optional prebuilt ``cKDTree(target_points)``.
    Returns:
        correct: (n, T) bool, some target point q has ``|p - q| <= d`` and
            ``arccos|t_p . t_q| < a``; nn_dist: (n,) float64 distance to the nearest target point, metres.
    """
    qp = np.asarray(query_points, dtype=np.float64).reshape(-1, 3)
    qt = np.asarray(query_tangents, dtype=np.float64).reshape(-1, 3)
    tp = np.asarray(target_points, dtype=np.float64).reshape(-1, 3)
    tt = np.asarray(target_tangents, dtype=np.float64).reshape(-1, 3)
    if len(qp) != len(qt) or len(tp) != len(tt) or len(tp) == 0:
        raise ValueError(f"{_WHERE}: correct_points got {len(qp)} query points / {len(qt)} tangents, "
                         f"{len(tp)} target points / {len(tt)} tangents (targets must be non-empty)")
    if k0 < 1 or k_cap < k0:
        raise ValueError(f"{_WHERE}: need 1 <= k0 <= k_cap, got k0={k0}, k_cap={k_cap}")
    d_m = np.array([d for d, _ in thresholds], dtype=np.float64) * 1e-3  # (T,) metres
    cos_a = np.cos(np.deg2rad(np.array([a for _, a in thresholds], dtype=np.float64)))
    r_max = float(d_m.max())
    bound = r_max * (1.0 + 1e-9) + 1e-12  # cKDTree's bound is strict; the test is |p - q| <= d
    tree = cKDTree(tp) if tree is None else tree
    m = len(tp)
    tt_pad = np.concatenate([tt, np.zeros((1, 3))], 0)  # index m = "no neighbour"
    correct = np.zeros((len(qp), len(d_m)), dtype=bool)
    nn = np.empty(len(qp), dtype=np.float64)

    for s in range(0, len(qp), _CHUNK):
        sl = slice(s, min(s + _CHUNK, len(qp)))
        p, t = qp[sl], qt[sl]
        todo = np.arange(len(p))  # chunk-local indices still undecided for some threshold
        k = min(k0, m)
        first = True
        while todo.size:
            dist, idx = tree.query(p[todo], k=k, distance_upper_bound=bound, workers=-1)
            dist, idx = dist.reshape(len(todo), k), idx.reshape(len(todo), k)
            if first:
                nn[sl] = dist[:, 0]
                first = False
            cos = np.abs(np.einsum("nkc,nc->nk", tt_pad[idx], t[todo]))
            pos, decided = _decide(dist, cos, d_m, cos_a)
            if k >= m:  # every target point was returned: nothing remains unseen
                decided[:] = True
            correct[s + todo] |= pos
            todo = todo[~decided.all(axis=1)]
            if todo.size and 2 * k > k_cap:
                _ball(tree, p[todo], t[todo], tt, d_m, cos_a, correct, s + todo)
                break
            k = min(2 * k, m)
        far = ~np.isfinite(nn[sl])  # nearest target beyond max d: Chamfer needs its true distance
        if far.any():
            nn[sl][far] = tree.query(p[far], k=1, workers=-1)[0]
    return correct, nn


def _ball(tree: cKDTree, p: np.ndarray, t: np.ndarray, tt: np.ndarray, d_m: np.ndarray, cos_a: np.ndarray,
          correct: np.ndarray, rows: np.ndarray) -> None:
    """Settle the last undecided points with every target point within max d."""
    r = float(d_m.max()) * (1.0 + 1e-9) + 1e-12
    for j, nb in enumerate(tree.query_ball_point(p, r, workers=-1)):
        nb = np.asarray(nb, dtype=np.int64)
        if nb.size == 0:
            continue
        dist = np.linalg.norm(tree.data[nb] - p[j], axis=1)
        cos = np.abs(tt[nb] @ t[j])
        ok = (dist[:, None] <= d_m) & (cos[:, None] > cos_a)
        correct[rows[j]] |= ok.any(axis=0)


def _prepare(strands: StrandSet, side: str, side_id: int, cfg: StrandMetricConfig) -> tuple[np.ndarray, np.ndarray]:
    """Validate, subset and resample one side -> (P, 3) points and (P, 3) tangents, float64."""
    if not isinstance(strands, StrandSet):
        raise ValueError(f"{_WHERE}: {side} must be a StrandSet, got {type(strands).__name__}")
    if strands.num_strands == 0:
        raise ValueError(f"{_WHERE}: {side} StrandSet is empty (0 strands)")
    bad = ~np.isfinite(strands.points).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        strand = int(np.searchsorted(np.cumsum(strands.counts), i, side="right"))
        raise ValueError(f"{_WHERE}: {side} StrandSet has {int(bad.sum())} non-finite points "
                         f"(first: point {i}, strand {strand})")
    if cfg.max_strands is not None and strands.num_strands > cfg.max_strands:
        rng = np.random.default_rng([int(cfg.seed), side_id])
        strands = strands.subset(np.sort(rng.choice(strands.num_strands, int(cfg.max_strands), replace=False)))
    arr = resample_strands(strands, int(cfg.num_points)).as_array()
    return arr.reshape(-1, 3).astype(np.float64), point_tangents(arr).reshape(-1, 3)


def _check_frames(pp: np.ndarray, gp: np.ndarray, r_max_m: float) -> None:
    """Reject inputs that cannot share a frame: disjoint boxes, or scales 100x apart (mm vs m)."""
    lo_p, hi_p, lo_g, hi_g = pp.min(0), pp.max(0), gp.min(0), gp.max(0)
    diag_p, diag_g = float(np.linalg.norm(hi_p - lo_p)), float(np.linalg.norm(hi_g - lo_g))
    if max(diag_p, diag_g) > 100.0 * max(min(diag_p, diag_g), r_max_m):
        raise ValueError(f"{_WHERE}: pred and gt extents differ too much ({diag_p:.4g} vs {diag_g:.4g}; "
                         "unequal frames or units? both must be metres in one world frame)")
    gap = np.maximum(lo_p - hi_g, lo_g - hi_p).max()
    if gap > r_max_m:
        raise ValueError(f"{_WHERE}: pred and gt bounding boxes are {gap:.4g} apart "
                         "(unequal frames? both must be metres in one world frame)")


def _evaluate(pred: StrandSet, gt: StrandSet, cfg: StrandMetricConfig) -> tuple[pd.DataFrame, dict[str, float]]:
    cfg.validate()
    pp, pt = _prepare(pred, "pred", 0, cfg)
    gp, gt_t = _prepare(gt, "gt", 1, cfg)
    thr = tuple((float(d), float(a)) for d, a in cfg.thresholds)
    _check_frames(pp, gp, max(d for d, _ in thr) * 1e-3)
    ok_p, nn_p = correct_points(pp, pt, gp, gt_t, thr)  # precision: pred -> gt
    ok_r, nn_r = correct_points(gp, gt_t, pp, pt, thr)  # recall: gt -> pred
    P = 100.0 * ok_p.mean(axis=0)
    R = 100.0 * ok_r.mean(axis=0)
    F = np.where(P + R > 0, 2.0 * P * R / np.where(P + R > 0, P + R, 1.0), 0.0)
    table = pd.DataFrame({"d_mm": [d for d, _ in thr], "a_deg": [a for _, a in thr],
                          "precision": P, "recall": R, "fscore": F}, columns=list(METRIC_COLUMNS))
    c_pg, c_gp = 1e3 * float(nn_p.mean()), 1e3 * float(nn_r.mean())
    chamfer = {"chamfer_pred_to_gt_mm": c_pg, "chamfer_gt_to_pred_mm": c_gp, "chamfer_mm": 0.5 * (c_pg + c_gp)}
    return table, chamfer


def strand_metrics(pred: StrandSet, gt: StrandSet, config: StrandMetricConfig | None = None) -> pd.DataFrame:
    """Precision, recall and F-score (percent) of ``pred`` against ``gt`` (both metres, one frame).

    Returns:
        DataFrame with columns exactly ``d_mm, a_deg, precision, recall, fscore``, one row per threshold.
    """
    return _evaluate(pred, gt, config or StrandMetricConfig())[0]


def chamfer_metrics(pred: StrandSet, gt: StrandSet, config: StrandMetricConfig | None = None) -> dict[str, float]:
    """Chamfer distance over the resampled points, mm.

    Returns:
        ``chamfer_pred_to_gt_mm`` (mean over predicted points of the distance to the nearest gt point),
        ``chamfer_gt_to_pred_mm`` (the reverse) and ``chamfer_mm`` (the mean of the two).
    """
    return _evaluate(pred, gt, config or StrandMetricConfig())[1]


def evaluate_strands(pred: StrandSet, gt: StrandSet, subject: str, method: str,
                     config: StrandMetricConfig | None = None) -> pd.DataFrame:
    """Tidy per-threshold table of one reconstruction, columns in the order of ``TIDY_COLUMNS``.

    The Chamfer figures are repeated on every row; one evaluation pass serves both metrics.
    """
    table, chamfer = _evaluate(pred, gt, config or StrandMetricConfig())
    table.insert(0, "method", str(method))
    table.insert(0, "subject", str(subject))
    for key, value in chamfer.items():
        table[key] = value
    return table[list(TIDY_COLUMNS)]
