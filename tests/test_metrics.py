"""Known answers and invariants of hairlib.metrics (strand P/R/F, Chamfer, tables)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hairlib.io.strandset import StrandSet
from hairlib.metrics import (
    TIDY_COLUMNS, StrandMetricConfig, chamfer_metrics, collect, correct_points, evaluate_strands,
    paper_table, point_tangents, strand_metrics, to_latex, to_markdown, write_tables,
)


def grid_strands(n_side: int = 4, length: float = 0.02, spacing: float = 0.01, points: int = 30) -> np.ndarray:
    """(n_side^2, points, 3) straight strands along +z, roots on a grid in z = 0 (metres)."""
    xs = np.arange(n_side) * spacing
    roots = np.stack(np.meshgrid(xs, xs, indexing="ij"), -1).reshape(-1, 2)
    s = np.linspace(0.0, length, points)
    out = np.zeros((len(roots), points, 3))
    out[:, :, :2] = roots[:, None, :]
    out[:, :, 2] = s[None, :]
    return out


def curly_strands(n: int = 60, points: int = 40, seed: int = 0) -> np.ndarray:
    """(n, points, 3) smooth random curves near a sphere of radius 0.1 m."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    s = np.linspace(0, 1, points)[None, :, None]
    wiggle = 0.01 * np.sin(2 * np.pi * (s * rng.uniform(1, 3, (n, 1, 3)) + rng.uniform(0, 1, (n, 1, 3))))
    return 0.1 * d[:, None, :] + 0.05 * s * d[:, None, :] + wiggle


def brute_force(qp, qt, tp, tt, thresholds):
    """O(n m) reference of the correctness test."""
    dist = np.linalg.norm(qp[:, None, :] - tp[None, :, :], axis=2)
    ang = np.degrees(np.arccos(np.clip(np.abs(qt @ tt.T), 0.0, 1.0)))
    return np.stack([((dist <= d * 1e-3) & (ang < a)).any(axis=1) for d, a in thresholds], axis=1)


def rows(df: pd.DataFrame, col: str) -> list[float]:
    return [round(float(v), 6) for v in df[col]]


def test_identical_strands_are_perfect():
    s = StrandSet.from_array(curly_strands())
    df = strand_metrics(s, s)
    assert list(df.columns) == ["d_mm", "a_deg", "precision", "recall", "fscore"]
    assert rows(df, "d_mm") == [2.0, 3.0, 4.0] and rows(df, "a_deg") == [20.0, 30.0, 40.0]
    for col in ("precision", "recall", "fscore"):
        assert rows(df, col) == [100.0] * 3
    assert chamfer_metrics(s, s)["chamfer_mm"] == pytest.approx(0.0, abs=1e-9)


def test_translation_by_2_5_mm():
    gt = grid_strands()
    pred = gt + np.array([0.0025, 0.0, 0.0])  # perpendicular to the straight strands, 10 mm apart
    df = strand_metrics(StrandSet.from_array(pred), StrandSet.from_array(gt))
    for col in ("precision", "recall", "fscore"):
        assert rows(df, col) == [0.0, 100.0, 100.0]
    ch = chamfer_metrics(StrandSet.from_array(pred), StrandSet.from_array(gt))
    for key in ("chamfer_pred_to_gt_mm", "chamfer_gt_to_pred_mm", "chamfer_mm"):
        assert ch[key] == pytest.approx(2.5, abs=1e-4)


def test_rotation_by_25_deg_fails_only_the_angle():
    # 4 mm straight strands; each turned by 25 deg about its own root (axis x, normal to the strand):
    # every tip moves 2 * 4 mm * sin(12.5 deg) = 1.73 mm < 2 mm, every tangent pair is at exactly 25 deg.
    gt = grid_strands(length=0.004)
    c, s = np.cos(np.radians(25)), np.sin(np.radians(25))
    rot = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    roots = gt[:, :1, :]
    pred = roots + (gt - roots) @ rot.T
    dist = np.linalg.norm(pred - gt, axis=2).max()
    assert dist < 0.002
    cfg = StrandMetricConfig(thresholds=((2.0, 20.0), (3.0, 30.0), (4.0, 40.0), (2.0, 24.0), (2.0, 26.0)))
    df = strand_metrics(StrandSet.from_array(pred), StrandSet.from_array(gt), cfg)
    for col in ("precision", "recall", "fscore"):
        assert rows(df, col) == [0.0, 100.0, 100.0, 0.0, 100.0]


def test_same_ground_truth_point_rule():
    tx, ty = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    q = np.zeros((1, 3))
    # a near gt point with the wrong angle, a right-angle one beyond d: wrong
    tp = np.array([[0.001, 0, 0], [0.005, 0, 0]])
    ok, nn = correct_points(q, tx[None], tp, np.stack([ty, tx]), ((2.0, 20.0),))
    assert not ok[0, 0] and nn[0] == pytest.approx(0.001)
    ok, _ = correct_points(q, tx[None], tp, np.stack([ty, tx]), ((6.0, 20.0),))
    assert ok[0, 0]
    # 300 wrong-angle points within 1 mm, a right-angle one at 1.5 mm: correct (re-query and ball paths)
    rng = np.random.default_rng(1)
    near = rng.normal(size=(300, 3))
    near *= (rng.uniform(0.1, 1.0, 300) * 1e-3 / np.linalg.norm(near, axis=1))[:, None]
    tp = np.concatenate([near, [[0, 0.0015, 0]]])
    tt = np.concatenate([np.repeat(ty[None], 300, 0), tx[None]])
    for k0, k_cap in ((8, 64), (8, 512), (1, 1)):
        ok, _ = correct_points(q, tx[None], tp, tt, ((2.0, 20.0), (1.2, 20.0)), k0=k0, k_cap=k_cap)
        assert ok[0].tolist() == [True, False], (k0, k_cap)


@pytest.mark.parametrize("k0,k_cap", [(8, 64), (2, 4), (1, 1), (4, 10_000)])
def test_matches_brute_force(k0, k_cap):
    rng = np.random.default_rng(k0)
    qp, tp = rng.uniform(0, 0.01, (400, 3)), rng.uniform(0, 0.01, (500, 3))
    qt, tt = rng.normal(size=(400, 3)), rng.normal(size=(500, 3))
    qt /= np.linalg.norm(qt, axis=1, keepdims=True)
    tt /= np.linalg.norm(tt, axis=1, keepdims=True)
    thresholds = tuple((d, a) for d in (0.3, 0.7, 1.0, 2.0, 4.0) for a in (5.0, 15.0, 40.0, 90.0))
    ok, nn = correct_points(qp, qt, tp, tt, thresholds, k0=k0, k_cap=k_cap)
    ref = brute_force(qp, qt, tp, tt, thresholds)
    assert 0 < ref.mean() < 1
    np.testing.assert_array_equal(ok, ref)
    np.testing.assert_allclose(nn, np.linalg.norm(qp[:, None] - tp[None], axis=2).min(1), rtol=1e-12)


@pytest.mark.parametrize("q_scale,t_scale", [(1.0, 1.0), (2.0, 0.5), (0.7, 1.3)])
def test_boundary_distances_and_tangent_norms_match_brute_force(q_scale, t_scale):
    # points on a 2^-11 m lattice far from the origin: many pairs lie exactly at a threshold distance
    # (up to float64 rounding), where the float32 6D search must still see every candidate; tangents
    # of any length (the 6D radius uses |t|), some of them zero (never correct)
    rng = np.random.default_rng(11)
    step, origin = 2.0**-11, np.array([0.3, -0.2, 0.25])
    grid = np.stack(np.meshgrid(*[np.arange(6)] * 3, indexing="ij"), -1).reshape(-1, 3)
    qp = origin + step * grid[rng.permutation(len(grid))[:150]]
    tp = origin + step * grid[rng.permutation(len(grid))[:180]]
    qt, tt = rng.normal(size=(150, 3)), rng.normal(size=(180, 3))
    qt *= q_scale / np.linalg.norm(qt, axis=1, keepdims=True)
    tt *= t_scale / np.linalg.norm(tt, axis=1, keepdims=True)
    qt[:7], tt[:9] = 0.0, 0.0
    thresholds = tuple((1e3 * step * r, a) for r in (1.0, 2.0, np.sqrt(5.0), 3.0, 4.0) for a in (10.0, 30.0, 60.0))
    for k0, k_cap in ((4, 64), (1, 2), (2, 1024)):
        ok, nn = correct_points(qp, qt, tp, tt, thresholds, k0=k0, k_cap=k_cap)
        ref = brute_force(qp, qt, tp, tt, thresholds)
        assert 0 < ref.mean() < 1
        np.testing.assert_array_equal(ok, ref, err_msg=str((k0, k_cap)))
        assert not ok[:7].any()
        np.testing.assert_allclose(nn, np.linalg.norm(qp[:, None] - tp[None], axis=2).min(1), rtol=1e-12)


def test_strand_metrics_match_brute_force():
    # dense random short strands: many crossings, so the recall pass mixes known and searched points
    rng = np.random.default_rng(7)
    def hairs(n):
        roots = rng.uniform(0, 0.012, (n, 1, 3))
        d = rng.normal(size=(n, 1, 3))
        bend = rng.normal(scale=0.3, size=(n, 1, 3))
        s = np.linspace(0, 0.004, 12)[None, :, None]
        return roots + s * d / np.linalg.norm(d, axis=2, keepdims=True) + s**2 / 0.004 * bend
    pred, gt = hairs(150), hairs(120)
    thresholds = ((0.5, 10.0), (1.0, 20.0), (2.0, 20.0), (2.0, 45.0), (3.0, 30.0), (4.0, 40.0))
    cfg = StrandMetricConfig(num_points=12, thresholds=thresholds)
    df = strand_metrics(StrandSet.from_array(pred), StrandSet.from_array(gt), cfg)
    from hairlib.io.strandset import resample_strands
    pa = resample_strands(StrandSet.from_array(pred), 12).as_array()
    ga = resample_strands(StrandSet.from_array(gt), 12).as_array()
    args = (pa.reshape(-1, 3).astype(np.float64), point_tangents(pa).reshape(-1, 3),
            ga.reshape(-1, 3).astype(np.float64), point_tangents(ga).reshape(-1, 3))
    prec = 100 * brute_force(*args, thresholds).mean(0)
    rec = 100 * brute_force(args[2], args[3], args[0], args[1], thresholds).mean(0)
    assert 0 < prec.min() and prec.max() < 100 and 0 < rec.min() and rec.max() < 100, (prec, rec)
    np.testing.assert_allclose(df["precision"], prec, atol=1e-9)
    np.testing.assert_allclose(df["recall"], rec, atol=1e-9)


def test_precision_recall_asymmetry():
    gt = grid_strands()
    pred = gt[::2]  # half of the strands, 10 mm from any other strand
    df = evaluate_strands(StrandSet.from_array(pred), StrandSet.from_array(gt), "s1", "half")
    assert rows(df, "precision") == [100.0] * 3
    assert rows(df, "recall") == [50.0] * 3
    assert df["fscore"].iloc[0] == pytest.approx(2 * 100 * 50 / 150)
    assert df["chamfer_pred_to_gt_mm"].iloc[0] == pytest.approx(0.0, abs=1e-6)
    assert df["chamfer_gt_to_pred_mm"].iloc[0] == pytest.approx(5.0, abs=1e-4)  # half the points 10 mm away


def test_tangents_and_resampling():
    t = point_tangents(grid_strands(n_side=1, points=5))
    np.testing.assert_allclose(t, np.tile([0, 0, 1.0], (1, 5, 1)))
    # uneven input sampling and a different point count give the same answer after resampling
    gt = curly_strands(n=20, points=60)
    pred = StrandSet.from_list([g[np.r_[0:30:3, 30:60]] for g in gt])  # fewer points, same curves
    df = strand_metrics(pred, StrandSet.from_array(gt))
    assert df["precision"].min() > 95 and df["recall"].min() > 95


def test_max_strands_subset_is_seeded():
    gt = StrandSet.from_array(curly_strands(n=120, seed=3))
    cfg = StrandMetricConfig(max_strands=40, seed=5)
    a = strand_metrics(gt, gt, cfg)
    b = strand_metrics(gt, gt, cfg)
    pd.testing.assert_frame_equal(a, b)
    assert 20 < a["recall"].iloc[0] < 60  # two different random 40-strand subsets of 120 strands
    c = strand_metrics(gt, gt, StrandMetricConfig(max_strands=None))
    assert rows(c, "recall") == [100.0] * 3


def test_validation_errors():
    good = StrandSet.from_array(grid_strands())
    empty = StrandSet.from_list([])
    with pytest.raises(ValueError, match="pred StrandSet is empty"):
        strand_metrics(empty, good)
    with pytest.raises(ValueError, match="gt StrandSet is empty"):
        strand_metrics(good, empty)
    bad = grid_strands()
    bad[3, 7, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite.*strand 3"):
        strand_metrics(StrandSet.from_array(bad), good)
    with pytest.raises(ValueError, match="unequal frames"):  # millimetres against metres
        strand_metrics(StrandSet.from_array(grid_strands() * 1000), good)
    far = strand_metrics(StrandSet.from_array(grid_strands() + 1.0), good)  # same size, 1 m away: scored 0
    assert (far[["precision", "recall", "fscore"]] == 0).all().all()
    with pytest.raises(ValueError, match="angle"):
        strand_metrics(good, good, StrandMetricConfig(thresholds=((2.0, 120.0),)))


def _tidy(subject: str, method: str, p: float) -> pd.DataFrame:
    thr = [(2.0, 20.0), (3.0, 30.0), (4.0, 40.0)]
    return pd.DataFrame({"subject": subject, "method": method, "d_mm": [d for d, _ in thr],
                         "a_deg": [a for _, a in thr], "precision": [p, p + 10, p + 20],
                         "recall": [p / 2, p / 2 + 1, p / 2 + 2], "fscore": [p / 3, p / 3 + 1, p / 3 + 2],
                         "chamfer_pred_to_gt_mm": 1.0, "chamfer_gt_to_pred_mm": 2.0, "chamfer_mm": 1.5})


def test_tidy_columns_and_collect(tmp_path):
    s = StrandSet.from_array(grid_strands(n_side=2))
    df = evaluate_strands(s, s, "subj", "ours")
    assert tuple(df.columns) == TIDY_COLUMNS and len(df) == 3
    paths = []
    for i, (subj, meth, p) in enumerate([("b", "ours", 50.0), ("a", "ours", 60.0), ("a", "base", 40.0)]):
        paths.append(tmp_path / f"{i}.csv")
        _tidy(subj, meth, p).iloc[::-1].to_csv(paths[-1], index=False)
    out = collect(paths)
    assert list(out.columns) == list(TIDY_COLUMNS)
    assert list(zip(out["subject"], out["method"]))[::3] == [("a", "base"), ("a", "ours"), ("b", "ours")]
    assert out["d_mm"].tolist()[:3] == [2.0, 3.0, 4.0]
    bad = tmp_path / "bad.csv"
    _tidy("a", "x", 1.0).drop(columns="recall").to_csv(bad, index=False)
    with pytest.raises(ValueError, match="bad.csv.*missing \\['recall'\\]"):
        collect([paths[0], bad])


def test_paper_table_and_renderers(tmp_path):
    tidy = pd.concat([_tidy("a", "base", 40.0), _tidy("a", "ours", 61.25), _tidy("b", "ours", 50.0)])
    table = paper_table(tidy)
    assert list(table.columns) == [(m, t) for m in ("Precision", "Recall", "F-score") for t in ("2/20", "3/30", "4/40")]
    assert list(table.index) == [("a", "base"), ("a", "ours"), ("b", "ours")]
    assert table.loc[("a", "ours"), ("Recall", "3/30")] == pytest.approx(61.25 / 2 + 1)
    avg = paper_table(tidy, average_subjects=True)
    assert list(avg.index) == ["base", "ours"]
    assert avg.loc["ours", ("Precision", "2/20")] == pytest.approx((61.25 + 50.0) / 2)
    md = to_markdown(table)
    assert md.splitlines()[0].startswith("| subject | method | Precision 2/20 |")
    assert "| a | ours | 61.2 | 71.2 | 81.2 | 30.6 |" in md and len(md.splitlines()) == 5
    tex = to_latex(table)
    assert r"\textbf{61.2} & \textbf{71.2}" in tex and r"40.0 & 50.0 & 60.0" in tex
    assert r"\textbf{50.0}" in tex  # the only row of subject b is the best there
    assert tex.count(r"\\") == 3 + 3 and r"\begin{tabular}{ll rrr | rrr | rrr}" in tex
    tex_avg = to_latex(avg)
    assert r"\textbf{55.6}" in tex_avg and "base & 40.0" in tex_avg
    paths = []
    for i, (_, g) in enumerate(tidy.groupby(["subject", "method"])):
        paths.append(tmp_path / f"{i}.csv")
        g.to_csv(paths[-1], index=False)
    write_tables(paths, tmp_path / "t/all.csv", tmp_path / "t/all.md", tmp_path / "t/all.tex")
    assert (tmp_path / "t/all.md").read_text() == md
    assert (tmp_path / "t/all.tex").read_text() == tex
    assert len(pd.read_csv(tmp_path / "t/all.csv")) == 9
