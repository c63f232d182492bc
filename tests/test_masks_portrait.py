"""Portrait mask backend (issue #15): face geometry, head region, colour refinement, fallback."""

from __future__ import annotations

import logging

import cv2
import numpy as np
import pytest

from hairlib.preprocess.masks_portrait import PortraitConfig, PortraitCues, _config_from_dict, portrait_probs
from hairlib.preprocess.portrait_refine import (RefineConfig, chain_polygon, face_geometry, face_regions, head_region,
                                                refine_hair)

H = W = 160
CX, CY, FA, FB = 80.0, 78.0, 22.0, 28.0  # face ellipse centre and semi-axes (pixels)


def _cycle(ids):
    return [[ids[i], ids[(i + 1) % len(ids)]] for i in range(len(ids))]


def fake_mesh():
    """478 mesh points with a face oval (ellipse), brows, eyes, lips at plausible places, and the
    worker's contour edge lists over them (index sets disjoint from 10, 152, 234, 454)."""
    pts = np.zeros((478, 3))
    pts[:, :2] = [CX, CY]
    t = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    oval_ids = list(range(300, 324))
    pts[oval_ids, 0], pts[oval_ids, 1] = CX + FA * np.sin(t), CY - FB * np.cos(t)
    pts[10, :2], pts[152, :2] = (CX, CY - FB), (CX, CY + FB)
    pts[234, :2], pts[454, :2] = (CX - FA, CY), (CX + FA, CY)
    contours = {"face_oval": _cycle(oval_ids)}
    base = 330
    for name, (ex, ey, rx, ry) in {"left_eye": (CX + 9, CY - 6, 5, 2), "right_eye": (CX - 9, CY - 6, 5, 2),
                                   "lips": (CX, CY + 14, 8, 3)}.items():
        ids = list(range(base, base + 8))
        s = np.linspace(0, 2 * np.pi, 8, endpoint=False)
        pts[ids, 0], pts[ids, 1] = ex + rx * np.cos(s), ey + ry * np.sin(s)
        contours[name] = _cycle(ids)
        base += 8
    for name, ex in (("left_eyebrow", CX + 9), ("right_eyebrow", CX - 9)):
        ids = list(range(base, base + 4))
        pts[ids, 0], pts[ids, 1] = np.linspace(ex - 6, ex + 6, 4), CY - 12
        contours[name] = [[ids[i], ids[i + 1]] for i in range(3)]
        base += 4
    return pts, contours


def fake_portrait(seed=0):
    """(image, true hair, true person): grey-blue backdrop, skin face ellipse, brown hair cap over the
    top and sides of the head, a dark-green torso; texture noise everywhere."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    face = ((xx - CX) / FA) ** 2 + ((yy - CY) / FB) ** 2 <= 1
    head = ((xx - CX) / (FA + 9)) ** 2 + ((yy - (CY - 6)) / (FB + 12)) ** 2 <= 1
    hair = head & ~face & (yy < CY + 10)
    torso = (yy > CY + FB + 4) & (np.abs(xx - CX) < 20 + 0.9 * (yy - CY - FB))
    neck = (np.abs(xx - CX) < 10) & (yy > CY) & (yy <= CY + FB + 6)
    person = hair | face | torso | neck
    img = np.empty((H, W, 3), np.float64)
    img[:] = (150, 165, 190)
    img[face | neck] = (215, 170, 140)
    img[hair] = (90, 60, 35)
    img[torso] = (40, 90, 60)
    img += rng.normal(0, 8, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8), hair, person


def _iou(a, b):
    return float((a & b).sum() / max((a | b).sum(), 1))


def test_chain_polygon_orders_a_shuffled_cycle_and_rejects_others():
    ids = [5, 9, 2, 7, 11]
    edges = _cycle(ids)
    rng = np.random.default_rng(1)
    rng.shuffle(edges)
    order = chain_polygon([e[::-1] if k % 2 else e for k, e in enumerate(edges)])
    assert sorted(order) == sorted(ids)
    i = order.index(5)
    rot = order[i:] + order[:i]
    assert rot in ([5, 9, 2, 7, 11], [5, 11, 7, 2, 9])
    with pytest.raises(ValueError, match="cycle"):
        chain_polygon([[1, 2], [2, 3], [3, 4]])  # open path
    with pytest.raises(ValueError, match="more than one cycle"):
        chain_polygon(_cycle([1, 2, 3]) + _cycle([4, 5, 6]))


def test_face_regions_split_the_oval_at_the_brows():
    pts, con = fake_mesh()
    geo = face_geometry(pts, con)
    assert geo.width == pytest.approx(2 * FA) and geo.height == pytest.approx(2 * FB)
    assert geo.brow == pytest.approx(CY - 12)
    core, forehead = face_regions((H, W), pts, con, geo)
    assert not (core & forehead).any()
    rows = np.nonzero(forehead)[0]
    assert rows.max() < geo.brow and rows.min() >= CY - FB - 1
    assert core[int(CY), int(CX)] and core[int(CY + 14), int(CX)]  # cheek level and the mouth
    assert not core[: int(geo.brow) - 1].any()


def test_head_region_reaches_the_crown_and_the_shoulders():
    pts, con = fake_mesh()
    geo = face_geometry(pts, con)
    cfg = RefineConfig()
    shape = (3 * H, W)
    reg = head_region(shape, geo, None, cfg)
    assert reg[int(CY - FB - 0.7 * cfg.top_frac * 2 * FB), int(CX)]  # above the forehead
    assert not reg[int(geo.chin + cfg.below_chin * geo.height) + 2, int(CX)]
    pose = np.zeros((33, 3))
    pose[[11, 12]] = [[CX + 30, CY + 60, 0.9], [CX - 30, CY + 60, 0.9]]
    low = head_region(shape, geo, pose, cfg)
    bottom = CY + 60 + cfg.below_shoulder * geo.height
    assert low[int(bottom) - 1, int(CX)] and not low[int(bottom) + 2, int(CX)]


def test_refine_hair_recovers_hair_from_a_weak_network_guess():
    img, hair_true, person = fake_portrait()
    pts, con = fake_mesh()
    geo = face_geometry(pts, con)
    core, forehead = face_regions((H, W), pts, con, geo)
    reg = head_region((H, W), geo, None, RefineConfig())
    weak = np.full((H, W), 0.2, np.float32)  # the network sees nothing: seeds come from the crown only
    soft, info = refine_hair(img, person, weak, core, forehead, reg, geo, RefineConfig())
    assert info["colour_model"] == "grabcut" and info["sure_hair_px"] > 0
    assert soft.dtype == np.float32 and soft.min() >= 0 and soft.max() <= 1
    iou = _iou(soft > 0.5, hair_true)
    assert iou > 0.85, iou
    none, _ = refine_hair(img, person, weak, core, forehead, reg, geo, RefineConfig(grabcut_iters=0, guided_radius=0))
    assert _iou(none > 0.5, hair_true) < iou  # the colour model is what finds the side hair here
    assert not (soft > 0.5)[core].any() and not (soft > 0.5)[~person].any()


def test_portrait_probs_and_the_no_face_fallback(caplog):
    img, hair_true, person = fake_portrait(2)
    pts, con = fake_mesh()
    cues = PortraitCues(selfie=person.astype(np.float32), pose_seg=None, points=pts, pose=None, contours=con)
    net = cv2.GaussianBlur(hair_true.astype(np.float32), (0, 0), 2.0) * 0.8
    hair, pp, info = portrait_probs(img, cues, net, PortraitConfig(), "007")
    assert info["face"] and _iou(hair > 0.5, hair_true) > 0.85
    assert (pp >= hair - 1e-6).all()
    cues.points = None
    with caplog.at_level(logging.WARNING, logger="hairlib.masks"):
        hair2, pp2, info2 = portrait_probs(img, cues, net, PortraitConfig(), "007")
    assert info2["fallback"] == "person-only" and "view 007" in caplog.text and "no face" in caplog.text
    np.testing.assert_allclose(hair2, np.where(person, net, 0))
    with pytest.raises(ValueError, match="view 007"):
        portrait_probs(img[:-1], cues, net, PortraitConfig(), "007")


def test_portrait_config_from_dict_names_bad_keys():
    cfg = _config_from_dict({"person_source": "selfie", "refine": {"grabcut_iters": 2}})
    assert cfg.person_source == "selfie" and cfg.refine.grabcut_iters == 2
    with pytest.raises(ValueError, match="colour"):
        _config_from_dict({"colour": 1})
    with pytest.raises(ValueError, match="refine"):
        _config_from_dict({"refine": {"iters": 2}})
    with pytest.raises(ValueError, match="person_source"):
        PortraitConfig(person_source="mask").validate()


def test_hair_coloured_collar_apart_from_the_crown_is_dropped():
    img, hair_true, person = fake_portrait(3)
    yy, xx = np.mgrid[0:H, 0:W]
    collar = person & (yy > CY + FB + 8) & (yy < CY + FB + 16) & (np.abs(xx - CX) < 30)
    img[collar] = (90, 60, 35)  # the hair's colour, and the network calls it hair
    pts, con = fake_mesh()
    geo = face_geometry(pts, con)
    core, forehead = face_regions((H, W), pts, con, geo)
    reg = head_region((H, W), geo, None, RefineConfig())
    net = np.where(collar | hair_true, 0.9, 0.1).astype(np.float32)
    kept, info = refine_hair(img, person, net, core, forehead, reg, geo, RefineConfig())
    loose, _ = refine_hair(img, person, net, core, forehead, reg, geo, RefineConfig(keep_connected=False))
    assert (loose > 0.5)[collar].mean() > 0.8  # the colour model alone takes the collar for hair
    assert (kept > 0.5)[collar].mean() < 0.05 and info["dropped_components_px"] > 0
    assert _iou(kept > 0.5, hair_true) > 0.85


def _mp_venv():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / ".venv-mediapipe"
    return root if (root / "bin" / "python").is_file() else None


@pytest.mark.skipif(_mp_venv() is None, reason="needs .venv-mediapipe (make mediapipe-venv)")
def test_portrait_backend_end_to_end_on_a_photo_and_a_faceless_view(tmp_path):
    """compute_masks_dir with the real MediaPipe worker: the astronaut photo gets face-guided masks,
    a blank view no face (listed as a fallback view) and, with no person either, is dropped."""
    import json

    import skimage.data
    import torch

    from hairlib.io.images import read_mask, write_image
    from hairlib.preprocess.masks import compute_masks_dir
    from hairlib.preprocess.segnet import SegNet

    torch.manual_seed(0)
    net = SegNet((8, 16, 24, 32)).eval()  # untrained: the plumbing, not the network, is under test
    torch.save({"model": net.state_dict(), "channels": [8, 16, 24, 32], "input_size": 64}, tmp_path / "segnet.pt")
    write_image(tmp_path / "scene" / "images" / "000.png", skimage.data.astronaut())
    write_image(tmp_path / "scene" / "images" / "001.png", np.full((120, 100, 3), 128, np.uint8))
    rep = compute_masks_dir(tmp_path / "scene", tmp_path / "masks", "portrait", min_views=1,
                            model_path=tmp_path / "segnet.pt", venv=_mp_venv())
    assert rep["mediapipe"] == "0.10.21" and rep["views"] == ["000"] and rep["fallback_views"] == ["001"]
    assert "001" in rep["dropped"] and rep["portrait_views"]["000"]["face"]
    assert 80 < rep["portrait_views"]["000"]["face_width_px"] < 110  # her face, by eye about 95 px wide
    hair = read_mask(tmp_path / "masks" / "hair" / "000.png") > 0.5
    person = read_mask(tmp_path / "masks" / "person" / "000.png") > 0.5
    assert hair.any() and not (hair & ~person).any()
    assert not hair[300:].any()  # nothing below the collar is hair (her hair ends above row 140)
    assert json.loads((tmp_path / "masks" / "masks.json").read_text())["fallback_views"] == ["001"]
