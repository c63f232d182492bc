"""Tests of hairlib.io.strandset: the StrandSet container and arc-length resampling."""

from __future__ import annotations

import numpy as np
import pytest

from hairlib.io.strandset import StrandSet, resample_polyline, resample_strands


def _arc(points: np.ndarray) -> np.ndarray:
    seg = np.linalg.norm(np.diff(points.astype(np.float64), axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def _curved(n: int, rng: np.random.Generator) -> np.ndarray:
    """A smooth helix-like strand with irregular sample spacing, metres."""
    t = np.sort(rng.uniform(0, 1, n))
    t[0], t[-1] = 0.0, 1.0
    return np.stack([0.01 * np.cos(6 * t), 0.01 * np.sin(6 * t), -0.2 * t], axis=1).astype(np.float32)


def test_container_basics() -> None:
    pts = np.arange(18, dtype=np.float32).reshape(6, 3)
    s = StrandSet(pts, [1, 2, 3], thickness=np.arange(6), colors=np.ones((6, 3)), info="x")
    assert s.num_strands == 3 and s.offsets.tolist() == [0, 1, 3]
    np.testing.assert_array_equal(s.roots, pts[[0, 1, 3]])
    assert [len(a) for a in s.split()] == [1, 2, 3]
    np.testing.assert_array_equal(s.strand(2), pts[3:6])
    sub = s.subset(np.array([2, 0]))
    assert sub.counts.tolist() == [3, 1] and sub.thickness.tolist() == [3, 4, 5, 0] and sub.info == "x"
    assert not s.is_uniform
    arr = np.arange(24, dtype=np.float32).reshape(2, 4, 3)
    np.testing.assert_array_equal(StrandSet.from_array(arr).as_array(), arr)
    with pytest.raises(ValueError, match="different point counts"):
        s.as_array()


def test_container_validation() -> None:
    with pytest.raises(ValueError, match="counts sum"):
        StrandSet(np.zeros((4, 3)), [2, 3])
    with pytest.raises(ValueError, match="at least one point"):
        StrandSet(np.zeros((2, 3)), [2, 0])
    with pytest.raises(ValueError, match="thickness"):
        StrandSet(np.zeros((2, 3)), [2], thickness=np.zeros(3))


def test_resample_keeps_roots_and_tips_uniform_and_variable() -> None:
    rng = np.random.default_rng(1)
    uniform = StrandSet.from_array(np.stack([_curved(7, rng) for _ in range(4)]))
    variable = StrandSet.from_list([_curved(n, rng) for n in (2, 5, 9, 30)])
    for s in (uniform, variable):
        out = resample_strands(s, 16)
        assert out.is_uniform and out.as_array().shape == (s.num_strands, 16, 3)
        tips = np.stack([a[-1] for a in s.split()])
        np.testing.assert_allclose(out.roots, s.roots, atol=1e-7)
        np.testing.assert_allclose(out.as_array()[:, -1], tips, atol=1e-7)


def test_equal_arc_length_spacing_known_answer() -> None:
    # an L-shaped strand, 1 m + 1 m, sampled unevenly: 5 samples at 0.5 m steps of arc length
    poly = np.array([[0, 0, 0], [0.2, 0, 0], [1, 0, 0], [1, 0.9, 0], [1, 1, 0]], np.float32)
    want = np.array([[0, 0, 0], [0.5, 0, 0], [1, 0, 0], [1, 0.5, 0], [1, 1, 0]], np.float32)
    np.testing.assert_allclose(resample_polyline(poly, 5), want, atol=1e-6)
    # the same through both StrandSet paths: uniform (vectorised) and variable-length
    np.testing.assert_allclose(resample_strands(StrandSet.from_array(poly[None]), 5).as_array()[0], want, atol=1e-6)
    mixed = StrandSet.from_list([poly, poly[:2]])
    np.testing.assert_allclose(resample_strands(mixed, 5).as_array()[0], want, atol=1e-6)


def test_equal_spacing_on_straight_strand_and_length_kept() -> None:
    t = np.array([0.0, 0.01, 0.013, 0.2, 0.5], np.float32)
    straight = np.stack([t, 2 * t, 0 * t], axis=1)
    out = resample_strands(StrandSet.from_array(straight[None]), 11).as_array()[0].astype(np.float64)
    steps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    np.testing.assert_allclose(steps, steps[0], rtol=1e-5)
    np.testing.assert_allclose(steps.sum(), _arc(straight)[-1], rtol=1e-6)
    # a curved strand resampled finely keeps its arc length (chords shorten it only slightly)
    rng = np.random.default_rng(2)
    curved = _curved(40, rng)
    fine = resample_polyline(curved, 400)
    assert _arc(fine)[-1] == pytest.approx(_arc(curved)[-1], rel=1e-3)
    assert _arc(fine)[-1] <= _arc(curved)[-1] + 1e-9


def test_uniform_and_per_strand_paths_agree() -> None:
    rng = np.random.default_rng(3)
    arr = np.stack([_curved(12, rng) for _ in range(5)])
    fast = resample_strands(StrandSet.from_array(arr), 9).as_array()
    slow = np.stack([resample_polyline(a, 9) for a in arr])
    np.testing.assert_allclose(fast, slow, atol=1e-6)


def test_zero_length_and_single_point_strands() -> None:
    root = np.array([0.1, 0.2, 0.3], np.float32)
    zero = np.repeat(root[None], 4, 0)
    ok = np.array([[0, 0, 0], [0, 0, 1], [0, 0, 2], [0, 0, 3]], np.float32)
    # uniform path: one zero-length strand among normal ones
    out = resample_strands(StrandSet.from_array(np.stack([zero, ok])), 6).as_array()
    np.testing.assert_allclose(out[0], np.repeat(root[None], 6, 0))
    np.testing.assert_allclose(out[1, :, 2], np.linspace(0, 3, 6), atol=1e-6)
    # variable path: a 1-point strand and a zero-length strand
    out = resample_strands(StrandSet.from_list([root[None], zero[:2], ok]), 3).as_array()
    np.testing.assert_allclose(out[0], np.repeat(root[None], 3, 0))
    np.testing.assert_allclose(out[1], np.repeat(root[None], 3, 0))
    assert np.isfinite(out).all()


def test_repeated_points_inside_a_strand() -> None:
    poly = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0]], np.float32)
    want = np.stack([np.linspace(0, 2, 5), np.zeros(5), np.zeros(5)], 1)
    np.testing.assert_allclose(resample_polyline(poly, 5), want, atol=1e-6)
    np.testing.assert_allclose(resample_strands(StrandSet.from_array(poly[None]), 5).as_array()[0], want, atol=1e-6)


def test_attributes_dropped_info_kept_empty_ok() -> None:
    s = StrandSet(np.zeros((3, 3)), [3], thickness=np.ones(3), info="salon")
    out = resample_strands(s, 4)
    assert out.thickness is None and out.info == "salon"
    empty = resample_strands(StrandSet.from_list([]), 4)
    assert empty.num_strands == 0 and empty.points.shape == (0, 3)


def test_num_points_below_two_rejected_per_strand_path() -> None:
    with pytest.raises(ValueError, match="num_points"):
        resample_polyline(np.zeros((3, 3)), 1)
    with pytest.raises(ValueError, match="num_points"):
        resample_strands(StrandSet(np.random.default_rng(0).random((5, 3)), [2, 3]), 1)


def test_num_points_below_two_rejected_uniform_path() -> None:
    with pytest.raises(ValueError, match="num_points"):
        resample_strands(StrandSet.from_array(np.random.default_rng(0).random((2, 4, 3))), 1)
