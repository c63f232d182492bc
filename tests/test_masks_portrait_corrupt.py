"""Mask corruption for the Stage I robustness benchmark (issue #15): target IoU, seeding, drop-half."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hairlib.io.images import read_mask, write_mask
from hairlib.preprocess.mask_corrupt import CorruptConfig, corrupt_mask, corrupt_masks_dir, drop_half, iou


def _hair(shape=(96, 96), c=(48, 40), r=(26, 18)):
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    return ((xx - c[0]) / r[0]) ** 2 + ((yy - c[1]) / r[1]) ** 2 <= 1


@pytest.mark.parametrize("target", [0.6, 0.7, 0.85])
def test_corrupt_mask_lands_near_the_target_iou(target):
    m = _hair()
    for seed in range(5):
        c, rec = corrupt_mask(m, np.random.default_rng(seed), CorruptConfig(target_iou=target))
        assert abs(iou(c, m) - target) < 0.05, (seed, rec)
        assert rec["iou"] == pytest.approx(iou(c, m)) and not np.array_equal(c, m)


def test_corrupt_mask_is_seeded_and_empty_masks_pass_through():
    m = _hair()
    a, _ = corrupt_mask(m, np.random.default_rng(3))
    b, _ = corrupt_mask(m, np.random.default_rng(3))
    c, _ = corrupt_mask(m, np.random.default_rng(4))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    e, rec = corrupt_mask(np.zeros((8, 8), bool), np.random.default_rng(0))
    assert not e.any() and rec["iou"] == 1.0


def test_drop_half_removes_half_the_area_on_one_side():
    m = _hair()
    out, rec = drop_half(m, np.random.default_rng(1))
    assert not (out & ~m).any()
    assert out.sum() == pytest.approx(0.5 * m.sum(), rel=0.03)
    assert rec["iou"] == pytest.approx(0.5, abs=0.02)


def test_corrupt_masks_dir_writes_all_views_and_keeps_person_consistent(tmp_path):
    src = tmp_path / "masks"
    for i in range(4):
        hair = _hair(c=(40 + 4 * i, 40))
        person = hair | (np.mgrid[0:96, 0:96][0] > 60)
        write_mask(src / "hair" / f"{i:03d}.png", hair)
        write_mask(src / "person" / f"{i:03d}.png", person)
    rep = corrupt_masks_dir(src, tmp_path / "bad", CorruptConfig(seed=5))
    assert len(rep["dropped_views"]) == 1 and abs(rep["mean_iou_corrupted"] - 0.7) < 0.05
    assert json.loads((tmp_path / "bad" / "corrupt.json").read_text())["views"] == rep["views"]
    for i in range(4):
        h = read_mask(tmp_path / "bad" / "hair" / f"{i:03d}.png") > 0.5
        b = read_mask(tmp_path / "bad" / "bust" / f"{i:03d}.png") > 0.5
        p = read_mask(tmp_path / "bad" / "person" / f"{i:03d}.png") > 0.5
        assert not (h & b).any() and np.array_equal(h | b, p)
        assert iou(h, read_mask(src / "hair" / f"{i:03d}.png") > 0.5) == pytest.approx(rep["views"][f"{i:03d}"]["iou"])
    again = corrupt_masks_dir(src, tmp_path / "bad2", CorruptConfig(seed=5))
    assert again["views"] == rep["views"]
    with pytest.raises(ValueError, match="target_iou"):
        corrupt_masks_dir(src, tmp_path / "x", CorruptConfig(target_iou=1.5))
    with pytest.raises(ValueError, match="no hair masks"):
        corrupt_masks_dir(tmp_path / "none", tmp_path / "y")
