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

The test is exact. Candidates come from a KD-tree (pykdtree) over the tangent-augmented target
points ``(q, +-lambda t_q)`` (6D, float32, both signs as tangents are undirected), whose nearest
neighbours tend to satisfy both conditions at once; each candidate is then tested in float64 on the
original points and tangents. A query point is decided for a threshold as soon as one candidate
passes (positive) or the k-th 6D neighbour lies beyond the 6D radius that holds every passing pair,
``sqrt(d^2 + lambda^2 (2 - 2 cos a))`` plus a float32 error margin (negative: every candidate was
seen). Undecided points are queried again with k doubled up to ``k_cap``, and the last few by
``query_ball_point`` in 3D. A 3D float64 KD-tree gives the nearest-neighbour distances of the
Chamfer distance. The test is symmetric in (p, q), so every passing pair met in the precision pass
also proves its ground-truth point for recall; the recall pass searches only the rest (and asks the
proven ones for their nearest neighbour only). Both sides are put in Z order first for memory
locality. All positions are in metres (world frame of the two inputs, which must agree);
thresholds and reported distances are in mm.
"""

from __future__ import annotations

import itertools
from concurrent.futures import ThreadPoolExecutor
import logging

import numpy as np
import pandas as pd
from pykdtree.kdtree import KDTree
from scipy.spatial import cKDTree

from hairlib.io.strandset import StrandSet, resample_strands
from hairlib.metrics.config import StrandMetricConfig

_WHERE = "hairlib.metrics.strands"
log = logging.getLogger(__name__)
TIDY_COLUMNS: tuple[str, ...] = (
    "subject", "method", "d_mm", "a_deg", "precision", "recall", "fscore",
    "chamfer_pred_to_gt_mm", "chamfer_gt_to_pred_mm", "chamfer_mm",
)
METRIC_COLUMNS: tuple[str, ...] = ("d_mm", "a_deg", "precision", "recall", "fscore")
_WORKERS = 2  # threads of the two-sided search and the KD-tree ball queries (set_workers)


def set_workers(threads: int | None) -> None:
    """Threads of the metric's searches (rule ``evaluate_strands`` passes its ``threads``); None: 2.
    The figures do not depend on it (each query's answer is exact)."""
    global _WORKERS
    _WORKERS = 2 if threads is None else max(1, int(threads))


_CHUNK = 1 << 18  # query points per KD-tree call (two calls run at a time): bounds memory to ~200 MB


# StrandMetricConfig lives in hairlib.metrics.config (the evaluation stage's typed config).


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


def correct_points(
    query_points: np.ndarray,
    query_tangents: np.ndarray,
    target_points: np.ndarray,
    target_tangents: np.ndarray,
    thresholds: tuple[tuple[float, float], ...],
    k0: int = 4,
    k_cap: int = 64,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact per-point correctness test and nearest-neighbour distance.

    Args:
        query_points: (n, 3) metres. query_tangents: (n, 3) undirected unit tangents.
        target_points: (m, 3) metres, same frame. target_tangents: (m, 3).
        thresholds: T pairs (d in mm, a in deg).
        k0: first number of neighbours asked for in the tangent-augmented space; doubled for
            undecided points up to k_cap, beyond which ``query_ball_point`` settles the rest.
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
    correct, nn, _ = _search(qp, qt, _Targets(tp, tt, thresholds), thresholds, k0=k0, k_cap=k_cap)
    return correct, nn


def _lambda(thresholds: tuple[tuple[float, float], ...]) -> float:
    """Weight (metres) of the tangent in the 6D search space (p, lambda t).

    A pair passing (d, a) lies within 6D distance sqrt(d^2 + lambda^2 (2 - 2 cos a)); lambda balances
    the two terms over the thresholds (5.8 mm for the paper's 2/20, 3/30, 4/40), times 0.7, which
    decided the most points per neighbour on procedural hair.
    """
    d = np.array([d for d, _ in thresholds]) * 1e-3
    c = 2.0 - 2.0 * np.cos(np.deg2rad(np.array([a for _, a in thresholds])))
    return 0.7 * float(np.sqrt(np.mean(d**2 / c)))


class _Targets:
    """The target side of the search: points, tangents and the trees built on them.

    ``tree3``: 3D float32 KD-tree (nearest neighbour for Chamfer, ~1e-7 relative). ``tree6``: float32 KD-tree over
    the 2m points ``(q, +lambda t_q)`` and ``(q, -lambda t_q)`` (undirected tangents), so that
    ``min_s |(p, lambda t_p) - (q, s lambda t_q)|^2 = |p - q|^2 + lambda^2 (|t_p|^2 + |t_q|^2 - 2 |t_p . t_q|)``.
    """

    def __init__(self, points: np.ndarray, tangents: np.ndarray, thresholds: tuple[tuple[float, float], ...]):
        self.points, self.tangents, self.m = points, tangents, len(points)
        self.lam = _lambda(thresholds)
        self.t2max = float(np.einsum("mc,mc->m", tangents, tangents).max())
        self.scale = float(np.abs(points).max()) + self.lam * np.sqrt(self.t2max)
        self.tree3 = KDTree(np.ascontiguousarray(points, dtype=np.float32))
        six = np.empty((2 * self.m, 6), dtype=np.float32)
        six[: self.m, :3] = six[self.m:, :3] = points
        np.multiply(tangents, self.lam, out=six[: self.m, 3:])
        np.negative(six[: self.m, 3:], out=six[self.m:, 3:])
        self.tree6 = KDTree(six)
        self.points_pad = np.concatenate([points, np.zeros((1, 3))], 0)  # index m = "no neighbour"
        self.tangents_pad = np.concatenate([tangents, np.zeros((1, 3))], 0)  # zero tangent: never passes
        self._ball_tree: cKDTree | None = None

    @property
    def ball_tree(self) -> cKDTree:
        """3D scipy tree for the last ball queries, built on first use."""
        if self._ball_tree is None:
            self._ball_tree = cKDTree(self.points, balanced_tree=False, compact_nodes=False)
        return self._ball_tree


def _search(qp: np.ndarray, qt: np.ndarray, tg: _Targets, thresholds: tuple[tuple[float, float], ...],
            known: np.ndarray | None = None, k0: int = 4, k_cap: int = 64, mark_hits: bool = False,
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The exact search behind ``correct_points``.

    Candidates come from the 6D tree; both conditions are then tested in float64 on the original
    points and tangents, so a passing candidate proves a point correct exactly. A point is proven
    wrong at (d, a) when its k-th 6D neighbour lies beyond ``R = sqrt(d^2 + lambda^2 (|t_p|^2 +
    max|t_q|^2 - 2 cos a))`` (plus a float32 error margin): every passing pair lies within R, so all
    were seen. ``known`` (n, T) marks query points already proven correct (a passing pair found from
    the other side: the test is symmetric); those thresholds are not searched again. With
    ``mark_hits`` the (m, T) target points that took part in a passing pair are returned as well.
    """
    d_m = np.array([d for d, _ in thresholds], dtype=np.float64) * 1e-3  # (T,) metres
    cos_a = np.cos(np.deg2rad(np.array([a for _, a in thresholds], dtype=np.float64)))
    bound = float(d_m.max()) * (1.0 + 1e-9) + 1e-12  # cKDTree's bound is strict; the test is |p - q| <= d
    n, m, n_thr, lam = len(qp), tg.m, len(d_m), tg.lam
    correct = np.zeros((n, n_thr), dtype=bool) if known is None else known.astype(bool, copy=True)
    nn = np.empty(n)
    hits = np.zeros((m + 1, n_thr), dtype=bool) if mark_hits else None
    qt2 = np.einsum("nc,nc->n", qt, qt)
    # float32 error of a 6D distance: coordinates rounded and differenced in float32 (absolute) and
    # squares summed in float32 (relative); both bounded with a wide margin
    slack = 1e-6 * max(tg.scale, float(np.abs(qp).max(initial=0.0)) + lam * float(np.sqrt(qt2.max(initial=0.0))))

    def chunk(s: int) -> None:
        e = min(s + _CHUNK, n)
        # nearest neighbour (Chamfer): found in the float32 tree, its distance recomputed in float64
        nn[s:e] = _exact_nn(tg, qp[s:e], bound)
        # still undecided somewhere; a zero query tangent passes no angle test: nothing to search
        todo = s + np.flatnonzero(~correct[s:e].all(axis=1) & (qt2[s:e] > 0))
        k = min(k0, 2 * m)
        while todo.size:
            if k > k_cap:
                correct[todo] |= _ball(tg, qp[todo], qt[todo], d_m, cos_a, bound, hits)
                break
            q6 = np.empty((len(todo), 6), dtype=np.float32)
            q6[:, :3], q6[:, 3:] = qp[todo], lam * qt[todo]
            r2 = d_m**2 + lam**2 * (qt2[todo, None] + tg.t2max - 2.0 * cos_a)  # (n, T) squared 6D radii
            radius = np.sqrt(np.maximum(r2, 0.0)) * (1.0 + 1e-5) + slack
            d6, i6 = tg.tree6.query(q6, k=k, distance_upper_bound=float(radius.max()) * (1.0 + 1e-6))
            d6, i6 = d6.reshape(len(todo), k), i6.reshape(len(todo), k).astype(np.int64)
            idx = np.where(i6 < 2 * m, i6 % m, m)  # 6D index -> target point (m: no neighbour)
            pos = _test(tg, idx, qp[todo], qt[todo], d_m, cos_a, correct[todo], hits)
            correct[todo] = pos
            # decided: positive, or the k-th 6D neighbour lies beyond R (every candidate was seen)
            decided = pos | (d6[:, -1:] > radius) if k < 2 * m else np.ones_like(pos)
            todo = todo[~decided.all(axis=1)]
            k = min(2 * k, 2 * m)
        far = s + np.flatnonzero(~np.isfinite(nn[s:e]))  # nearest target beyond max d (for Chamfer)
        if far.size:
            nn[far] = _exact_nn(tg, qp[far], None)

    # two chunks at a time: the KD-tree queries are parallel already, the numpy tests around them
    # are not; chunks write disjoint rows of ``correct`` / ``nn`` (``hits`` only ever gets True)
    with ThreadPoolExecutor(max_workers=_WORKERS) as pool:
        list(pool.map(chunk, range(0, n, _CHUNK)))
    return correct, nn, None if hits is None else hits[:m]


def _exact_nn(tg: _Targets, p: np.ndarray, bound: float | None) -> np.ndarray:
    """(n,) float64 distance from each of ``p`` (n, 3) to its nearest target (inf beyond ``bound``):
    the neighbour comes from the float32 tree, the distance is recomputed exactly in float64."""
    kw = {} if bound is None else {"distance_upper_bound": bound * (1.0 + 1e-5)}
    _, idx = tg.tree3.query(np.ascontiguousarray(p, dtype=np.float32), k=1, **kw)
    idx = idx.astype(np.int64).reshape(-1)
    ok = idx < tg.m
    out = np.full(len(p), np.inf)
    out[ok] = np.linalg.norm(tg.points[idx[ok]] - p[ok], axis=1)
    if bound is not None:
        out[out > bound] = np.inf
    return out


def _test(tg: _Targets, idx: np.ndarray, p: np.ndarray, t: np.ndarray, d_m: np.ndarray, cos_a: np.ndarray,
          pos: np.ndarray, hits: np.ndarray | None) -> np.ndarray:
    """(n, T) ``pos`` or-ed with the exact float64 test of the (n, k) candidates ``idx`` (m = none)."""
    dist = np.linalg.norm(tg.points_pad[idx] - p[:, None, :], axis=2)  # (n, k) float64
    cos = np.abs(np.einsum("nkc,nc->nk", tg.tangents_pad[idx], t))  # (n, k) |t_p . t_q|
    for j in range(len(d_m)):
        ok = (dist <= d_m[j]) & (cos > cos_a[j])  # (n, k): both tests on the same q
        pos[:, j] |= ok.any(axis=1)
        if hits is not None:
            hits[idx[ok], j] = True
    return pos


def _ball(tg: _Targets, p: np.ndarray, t: np.ndarray, d_m: np.ndarray, cos_a: np.ndarray, r: float,
          hits: np.ndarray | None) -> np.ndarray:
    """(n, T) correctness of the last undecided points from every target point within ``r``."""
    tp, tt = tg.points, tg.tangents
    lists = tg.ball_tree.query_ball_point(p, r, workers=_WORKERS, return_sorted=False)
    lengths = np.fromiter((len(nb) for nb in lists), dtype=np.int64, count=len(lists))
    flat = np.fromiter(itertools.chain.from_iterable(lists), dtype=np.int64, count=int(lengths.sum()))
    rows = np.repeat(np.arange(len(p)), lengths)
    dist = np.linalg.norm(tp[flat] - p[rows], axis=1)
    cos = np.abs(np.einsum("nc,nc->n", tt[flat], t[rows]))
    ok = (dist[:, None] <= d_m) & (cos[:, None] > cos_a)  # (L, T)
    pos = np.zeros((len(p), len(d_m)), dtype=bool)
    for j in range(len(d_m)):
        pos[rows[ok[:, j]], j] = True
        if hits is not None:
            hits[flat[ok[:, j]], j] = True
    return pos


def _spatial_order(points: np.ndarray, cell: float = 0.004) -> np.ndarray:
    """(P,) permutation sorting points by a Morton (Z-order) code of ``cell``-metre voxels.

    Queries that follow each other and the data they visit then lie close in memory.
    """
    v = np.floor((points - points.min(axis=0)) / cell).astype(np.int64)
    np.clip(v, 0, (1 << 21) - 1, out=v)
    code = np.zeros(len(points), dtype=np.int64)
    for bit in range(int(v.max(initial=0)).bit_length()):
        for axis in range(3):
            code |= ((v[:, axis] >> bit) & 1) << (3 * bit + axis)
    return np.argsort(code, kind="stable")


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
    if gap > r_max_m:  # scored honestly (all zero), but almost always a frame mix-up: say so
        log.warning("%s: pred and gt bounding boxes are %.4g m apart: every score will be 0 "
                    "(unequal frames? both must be metres in one world frame)", _WHERE, gap)


def _evaluate(pred: StrandSet, gt: StrandSet, cfg: StrandMetricConfig) -> tuple[pd.DataFrame, dict[str, float]]:
    cfg.validate()
    thr = tuple((float(d), float(a)) for d, a in cfg.thresholds)

    def side(strands: StrandSet, name: str, side_id: int) -> tuple[np.ndarray, np.ndarray]:
        p, t = _prepare(strands, name, side_id, cfg)
        # Points in Z order: queries that follow each other and the data they visit lie close in
        # memory. Only means are reported, so the order of the points does not matter otherwise.
        order = _spatial_order(p)
        return p[order], t[order]

    # the two sides are independent until the search: prepare them and build their trees on two
    # threads (numpy and the KD-tree builds release the GIL)
    with ThreadPoolExecutor(max_workers=_WORKERS) as pool:
        fp, fg = pool.submit(side, pred, "pred", 0), pool.submit(side, gt, "gt", 1)
        (pp, pt), (gp, gt_t) = fp.result(), fg.result()
        _check_frames(pp, gp, max(d for d, _ in thr) * 1e-3)
        tg, tp = pool.submit(_Targets, gp, gt_t, thr), pool.submit(_Targets, pp, pt, thr)
        targets_gt, targets_pred = tg.result(), tp.result()
    # precision: pred -> gt; every passing pair found there also proves its gt point for recall
    ok_p, nn_p, gt_hit = _search(pp, pt, targets_gt, thr, mark_hits=True)
    ok_r, nn_r, _ = _search(gp, gt_t, targets_pred, thr, known=gt_hit)  # recall: gt -> pred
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
