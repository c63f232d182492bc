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
    # each logged loss is one augmented batch of 6 (issue #15's photometric augmentation spreads it by
    # about +-0.3 at 80 steps: last three 0.94, 0.77, 1.54 against 1.26, 0.96 first); the held-out
    # IoU check below is the learning test, this one only that the loss comes down at all
    assert curve["total"].iloc[-3:].min() < 0.8 * curve["total"].iloc[:2].mean()
    ev = pd.read_csv(tmp_path / "run/reports/segnet_eval.csv")
    # measured 0.39-0.45 against the all-hair baseline's 0.29 (renders vary with thread timing)
    assert ev["iou_hair"].mean() > ev["baseline_all_hair_iou"].mean() + 0.05
    assert (tmp_path / "run/reports/segnet_eval.md").is_file()
    assert (tmp_path / "run/reports/astronaut_overlay.png").is_file()
    assert "| predicted hair area |" in (tmp_path / "run/reports/astronaut.md").read_text()
    assert set(ev["set"]) == {"plain", "portrait"} and "Target: hair IoU >= 0.9 on `plain`" in (
        tmp_path / "run/reports/segnet_eval.md").read_text()
    # the learned backend on an image of another size: probabilities at that size
    be = M.LearnedBackend(model)
    hair, person = be.predict(np.full((50, 70, 3), 90, np.uint8), "000")
    assert hair.shape == (50, 70) and np.all(person >= hair - 1e-6) and person.max() <= 1 + 1e-5
    # resume: a checkpoint at the last step means no further training, same weights
    before = {k: v.clone() for k, v in be.model.state_dict().items()}
    train_segnet(tmp_path / "run", profile="test", device="cpu", seed=0)
    after = M.LearnedBackend(model).model.state_dict()
    assert all(np.array_equal(before[k].numpy(), after[k].numpy()) for k in before)


# ---------------------------------------------------------------- training synthesis (seg_data)
def _fake_render(s=64):
    """A grey 'render' with a hair disc over a bust blob, and its uint8 coverages."""
    from hairlib.synth.render import BACKGROUND_RADIANCE, srgb_encode

    grey = int(round(float(srgb_encode(np.array([BACKGROUND_RADIANCE]))[0])))
    hair = _disc(s, s, 22, 32, 10)
    bust = (_disc(s, s, 40, 32, 14) | (_disc(s, s, 62, 32, 22))) & ~hair
    rgb = np.full((s, s, 3), grey, np.uint8)
    rgb[hair] = (40, 25, 15)
    rgb[bust] = (200, 150, 130)
    return rgb, hair.astype(np.uint8) * 255, bust.astype(np.uint8) * 255


def test_synthesize_view_portrait_framing_and_clothes_keep_labels_consistent():
    from hairlib.preprocess.seg_data import LABEL_BUST, LABEL_HAIR, SynthConfig, synthesize_view

    rgb, hair, bust = _fake_render()
    cfg = SynthConfig(p_portrait=1.0, p_clothes=1.0, portrait_top=(0.1, 0.1), portrait_width=(0.6, 0.6))
    rng = np.random.default_rng(0)
    for _ in range(10):
        img, lab = synthesize_view(rgb, hair, bust, rng, 96, cfg)
        assert img.shape == (96, 96, 3) and img.dtype == np.uint8 and lab.shape == (96, 96)
        person = lab > 0
        ys, xs = np.nonzero(person)
        assert abs(ys.min() - 9.6) <= 2  # the person's top at 10 % of the height
        hy, hx = np.nonzero(lab == LABEL_HAIR)
        # the hair disc (diameter 21 of a 45 px wide person) scaled to 0.6 * 96 px person width
        assert abs((hx.max() - hx.min() + 1) - 21 * 0.6 * 96 / 45) <= 3
        assert abs(hx.mean() - 48) <= 0.12 * 96 + 2
        # the torso runs to the bottom edge below the person and is bust, never over the hair
        assert np.all(lab[-1, int(hx.mean()) - 1:int(hx.mean()) + 2] == LABEL_BUST)
        assert (lab == LABEL_HAIR).sum() == pytest.approx(np.pi * 10.5 ** 2 * (0.6 * 96 / 45) ** 2, rel=0.15)


def test_synthesize_view_whole_view_without_clothes_has_no_extra_person():
    from hairlib.preprocess.seg_data import LABEL_HAIR, SynthConfig, synthesize_view

    rgb, hair, bust = _fake_render()
    cfg = SynthConfig(p_portrait=0.0, p_clothes=0.0, p_clothes_whole=0.0)
    rng = np.random.default_rng(1)
    for _ in range(10):
        _, lab = synthesize_view(rgb, hair, bust, rng, 64, cfg)
        # zoom 0.7-1.4 at the same size: person area within that range squared
        n0, n1 = ((hair > 127) | (bust > 127)).sum(), (lab > 0).sum()
        assert 0.7 ** 2 * 0.8 * n0 <= n1 <= 1.4 ** 2 * 1.1 * n0
        assert (lab == LABEL_HAIR).sum() <= 1.4 ** 2 * 1.1 * (hair > 127).sum()


def test_backgrounds_never_use_the_astronaut():
    from hairlib.preprocess import seg_data as D

    assert "astronaut" not in D._SK_IMAGES
    with pytest.raises(ValueError, match="astronaut.*never train"):
        D._skimage_image("astronaut")
    rng = np.random.default_rng(0)
    for _ in range(20):
        bg = D.random_background(rng, 40)
        assert bg.shape == (40, 40, 3) and bg.dtype == np.uint8


def test_astronaut_check_detector_and_report(tmp_path):
    import torch

    from hairlib.preprocess.segnet import SegNet, _face_and_eyes, astronaut_check

    import skimage.data
    box, eye, how = _face_and_eyes(skimage.data.astronaut())
    assert "Haar face and eye" in how
    assert abs(box[0] - 177) <= 10 and abs(box[1] - 66) <= 10 and 80 <= box[2] <= 110
    assert abs(eye - 102) <= 4  # pupils at row ~102 (read off the photo)
    torch.manual_seed(0)
    r = astronaut_check(SegNet((4, 8)).eval(), 32, tmp_path / "astronaut_overlay.png")
    ov = __import__("cv2").imread(str(tmp_path / "astronaut_overlay.png"))
    assert ov.shape == (512, 3 * 512, 3)
    for k in ("hair_fraction", "bust_fraction", "hair_share_in_head_box", "head_top_hair_cover",
              "person_fraction_below_face"):
        assert 0.0 <= r[k] <= 1.0
    assert r["hair_px"] == round(r["hair_fraction"] * 512 * 512)
    md = (tmp_path / "astronaut.md").read_text()
    assert "astronaut_overlay.png" in md and f"{r['hair_px']} px" in md and "Reading" in md
