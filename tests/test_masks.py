"""Hair / bust masks: post-processing, provided / onnx / learned backends, bad-view handling."""

from __future__ import annotations

import json
import logging
import warnings

import numpy as np
import pytest

from hairlib.io.images import read_mask, write_image, write_mask
from hairlib.preprocess import masks as M


def _disc(h: int, w: int, cy: float, cx: float, r: float) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w]
    return (yy - cy) ** 2 + (xx - cx) ** 2 <= r * r


def _scene(tmp_path, n=3, h=48, w=64, *, hair=True, bust=True, person=False):
    """A mask-only scene folder: images with a red 'hair' disc over a green 'person' disc."""
    root = tmp_path / "scene"
    for i in range(n):
        hm = _disc(h, w, 14 + i, 32, 10)
        pm = _disc(h, w, 26, 32, 18) | hm
        img = np.zeros((h, w, 3), np.uint8)
        img[..., 2] = 200
        img[pm] = (0, 200, 0)
        img[hm] = (200, 0, 0)
        write_image(root / "images" / f"{i:03d}.png", img)
        if hair:
            write_mask(root / "masks/hair" / f"{i:03d}.png", hm.astype(np.float32))
        if bust:
            write_mask(root / "masks/bust" / f"{i:03d}.png", (pm & ~hm).astype(np.float32))
        if person:
            write_mask(root / "masks/person" / f"{i:03d}.png", pm.astype(np.float32))
    return root


# ------------------------------------------------------------------ post-processing
def test_postprocess_fills_hole_drops_island_and_bust_is_person_minus_hair():
    h, w = 100, 120
    hair = _disc(h, w, 30, 60, 20)
    hair[30:33, 60:63] = False  # a 9 px hole (< 0.2% of 12000 px = 24 px)
    hair[90:92, 5:7] = True  # a 4 px island
    person = _disc(h, w, 55, 60, 40) | hair
    person[70:73, 40:43] = False  # hole in the bust
    big = _disc(h, w, 80, 100, 6)  # a 113 px hole in the person: kept
    person &= ~big
    m = M.postprocess_masks(hair.astype(np.float32), person.astype(np.float32))
    assert m.hair[31, 61] and not m.hair[90, 5]
    assert m.hair.sum() == _disc(h, w, 30, 60, 20).sum()
    assert m.person[71, 41] and not m.person[80, 100]
    assert np.array_equal(m.bust, m.person & ~m.hair)
    assert not np.any(m.bust & m.hair)
    # thresholds scale with the image: the same 9 px hole in a tiny image is above 0.2%
    small = np.ones((40, 40), bool)
    small[10:13, 10:13] = False
    assert not M.fill_small_holes(small, int(0.002 * small.size))[11, 11]
    assert M.drop_small_islands(small, 5).sum() == small.sum()


# ---------------------------------------------------------------- provided backend
def test_provided_round_trip(tmp_path):
    root = _scene(tmp_path)
    rep = M.compute_masks_dir(root, tmp_path / "out", "provided")
    assert rep["views"] == ["000", "001", "002"] and rep["dropped"] == {}
    for i in range(3):
        src_h = read_mask(root / "masks/hair" / f"{i:03d}.png") > 0.5
        src_b = read_mask(root / "masks/bust" / f"{i:03d}.png") > 0.5
        assert np.array_equal(read_mask(tmp_path / "out/hair" / f"{i:03d}.png") > 0.5, src_h)
        assert np.array_equal(read_mask(tmp_path / "out/bust" / f"{i:03d}.png") > 0.5, src_b)
        assert np.array_equal(read_mask(tmp_path / "out/person" / f"{i:03d}.png") > 0.5, src_h | src_b)
        assert (tmp_path / "out/preview" / f"{i:03d}.png").is_file()
    raw = __import__("cv2").imread(str(tmp_path / "out/hair/000.png"), -1)
    assert raw.dtype == np.uint8 and set(np.unique(raw)) <= {0, 255}
    assert json.loads((tmp_path / "out/masks.json").read_text())["backend"] == "provided"


def test_provided_h3ds_person_only_says_hair_is_missing(tmp_path):
    root = _scene(tmp_path, hair=False, bust=False, person=True)
    with pytest.raises(ValueError, match=r"masks/hair.*only masks/person.*H3DS.*'onnx' or 'learned'"):
        M.compute_masks_dir(root, tmp_path / "out", "provided")
    # with user hair masks next to the H3DS person masks it works, bust = person - hair
    root2 = _scene(tmp_path / "b", hair=True, bust=False, person=True)
    M.compute_masks_dir(root2, tmp_path / "out2", "provided")
    p = read_mask(root2 / "masks/person/001.png") > 0.5
    hm = read_mask(root2 / "masks/hair/001.png") > 0.5
    assert np.array_equal(read_mask(tmp_path / "out2/bust/001.png") > 0.5, p & ~hm)


# ---------------------------------------------------------------- bad views
def test_corrupt_image_and_empty_mask_dropped_with_warning_naming_view(tmp_path, caplog):
    root = _scene(tmp_path, n=4)
    (root / "images/001.png").write_bytes(b"\x89PNG\r\n\x1a\n not really a png")
    write_mask(root / "masks/hair/002.png", np.zeros((48, 64), np.float32))
    with caplog.at_level(logging.WARNING, logger="hairlib.masks"):
        rep = M.compute_masks_dir(root, tmp_path / "out", "provided")
    assert rep["views"] == ["000", "003"]
    assert "001" in rep["dropped"]["001"] and "corrupt" in rep["dropped"]["001"]
    assert "view 002" in rep["dropped"]["002"] and "hair mask is empty" in rep["dropped"]["002"]
    warned = " ".join(r.getMessage() for r in caplog.records if r.levelno == logging.WARNING)
    assert "dropping view 001" in warned and "dropping view 002" in warned
    assert not (tmp_path / "out/hair/001.png").exists() and (tmp_path / "out/hair/003.png").is_file()


def test_too_few_views_left_raises_naming_views(tmp_path):
    root = _scene(tmp_path, n=2)
    (root / "images/000.png").write_bytes(b"garbage")
    with pytest.raises(ValueError, match=r"only 1 of 2 views.*000\.png.*corrupt"):
        M.compute_masks_dir(root, tmp_path / "out", "provided")


# ---------------------------------------------------------------- onnx backend
@pytest.fixture(scope="module")
def colour_model(tmp_path_factory):
    """A 1x1-conv ONNX model with fixed weights: logits (bg, hair, person) = 10 (B, R, G)."""
    import onnx  # noqa: F401 - a dependency: fail, do not skip, when it is missing
    import torch
    conv = torch.nn.Conv2d(3, 3, 1)
    with torch.no_grad():
        conv.weight.zero_()
        conv.bias.zero_()
        conv.weight[0, 2] = conv.weight[1, 0] = conv.weight[2, 1] = 10.0
    path = tmp_path_factory.mktemp("onnx") / "colour.onnx"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(conv, torch.zeros(1, 3, 32, 32), str(path), dynamo=False, input_names=["x"], output_names=["y"])
    return path


def test_onnx_backend_labels_by_colour(tmp_path, colour_model):
    import onnxruntime  # noqa: F401 - a dependency: fail, do not skip, when it is missing
    root = _scene(tmp_path, hair=False, bust=False)
    cfg = M.OnnxMaskConfig(colour_model, input_size=(32, 32), mean=(0, 0, 0), std=(1, 1, 1),
                           hair_class_ids=(1,), person_class_ids=(2,), output="logits")
    M.compute_masks_dir(root, tmp_path / "out", "onnx", onnx=cfg)
    hm = _disc(48, 64, 15, 32, 10)
    pm = _disc(48, 64, 26, 32, 18) | hm
    got_h = read_mask(tmp_path / "out/hair/001.png") > 0.5
    got_p = read_mask(tmp_path / "out/person/001.png") > 0.5
    # 64x48 -> 32x32 -> back: only the boundary band may differ
    assert (got_h ^ hm).mean() < 0.03 and (got_p ^ pm).mean() < 0.03
    assert got_h[15, 32] and not got_h[40, 32] and got_p[40, 32] and not got_p[2, 2]
    # BGR order swaps R and B: the red hair is read as blue = background, the blue backdrop as hair
    be = M.OnnxBackend(M.OnnxMaskConfig(colour_model, input_size=(32, 32), mean=(0, 0, 0), std=(1, 1, 1),
                                        channel_order="BGR"))
    img = np.zeros((48, 64, 3), np.uint8)
    img[hm] = (200, 0, 0)
    img[~hm] = (0, 0, 200)
    hair, person = be.predict(img, "000")
    assert hair.shape == (48, 64) and hair[15, 32] < 0.01 and hair[2, 2] > 0.99 and np.all(person >= hair - 1e-6)


def test_onnx_config_errors(tmp_path, colour_model):
    import onnxruntime  # noqa: F401 - a dependency: fail, do not skip, when it is missing
    with pytest.raises(ValueError, match="missing.onnx: ONNX model file not found"):
        M.OnnxBackend(M.OnnxMaskConfig(tmp_path / "missing.onnx"))
    with pytest.raises(ValueError, match="class ids .* outside the model's 3 output classes"):
        M.OnnxBackend(M.OnnxMaskConfig(colour_model, input_size=(32, 32), hair_class_ids=(5,))).predict(
            np.zeros((20, 20, 3), np.uint8), "000")
    with pytest.raises(ValueError, match="unknown mask backend 'magic'"):
        M.compute_masks_dir(_scene(tmp_path), tmp_path / "o", "magic")


# ---------------------------------------------------------------- learned backend
@pytest.mark.slow
def test_learned_tiny_training_lowers_loss_and_beats_baseline(tmp_path):
    import pandas as pd

    from hairlib.preprocess.segnet import train_segnet

    model = train_segnet(tmp_path / "run", profile="test", device="cpu", seed=0)
    curve = pd.read_csv(tmp_path / "run/curve.csv")
    assert curve["total"].iloc[-3:].mean() < 0.8 * curve["total"].iloc[:2].mean()
    ev = pd.read_csv(tmp_path / "run/reports/segnet_eval.csv")
    assert ev["iou_hair"].mean() > ev["baseline_all_hair_iou"].mean() + 0.1
    assert (tmp_path / "run/reports/segnet_eval.md").is_file()
    assert (tmp_path / "run/reports/astronaut_overlay.png").is_file()
    # the learned backend on an image of another size: probabilities at that size
    be = M.LearnedBackend(model)
    hair, person = be.predict(np.full((50, 70, 3), 90, np.uint8), "000")
    assert hair.shape == (50, 70) and np.all(person >= hair - 1e-6) and person.max() <= 1 + 1e-5
    # resume: a checkpoint at the last step means no further training, same weights
    before = {k: v.clone() for k, v in be.model.state_dict().items()}
    train_segnet(tmp_path / "run", profile="test", device="cpu", seed=0)
    after = M.LearnedBackend(model).model.state_dict()
    assert all(np.array_equal(before[k].numpy(), after[k].numpy()) for k in before)
