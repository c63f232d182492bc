"""Tests of hairlib.synth.subject: a small generated subject checked against its own ground truth."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from hairlib.io.images import read_mask
from hairlib.io.meshes import read_mesh
from hairlib.io.scene import load_scene
from hairlib.io.strands import read_strands
from hairlib.synth.subject import SyntheticSubjectConfig, generate_subject

SMALL = dict(style="straight", length="medium", parting="left", num_strands=2000, num_views=4, width=128, height=128, spp=4)
TINY = dict(style="straight", length="short", parting="center", num_strands=300, num_views=2, width=64, height=80, spp=2)


@pytest.fixture(scope="module")
def subject(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth") / "subject"
    return generate_subject(root, SyntheticSubjectConfig(**SMALL, seed=3))


def test_scene_reads_back_with_ground_truth(subject):
    scene = load_scene(subject, require_masks=True)
    assert scene.num_views == 4 and scene.gt_strands is not None and scene.gt_bust is not None
    assert scene.meta["source"] == "hairlib.synth" and scene.meta["units"] == "m"
    assert scene.meta["config"]["num_strands"] == 2000 and scene.meta["config"]["seed"] == 3
    head = np.load(subject / "gt" / "head.npz")
    assert head["landmarks3d"].shape == (68, 3) and str(head["head_model"]) == scene.meta["head_model"]
    # the unit sphere of scale_mat holds the bust's head and is centred where the cameras look
    c, r = scene.scale_mat[:3, 3], scene.scale_mat[0, 0]
    assert np.allclose(c, head["head_center"]) and np.isclose(r, head["head_radius"])
    assert np.all(np.linalg.norm(head["landmarks3d"] - c, axis=1) < r)
    for cam in scene.cameras:
        uv, _ = cam.project(c)
        assert np.allclose(uv, [63.5, 63.5], atol=1e-6)
    strands = read_strands(scene.gt_strands)
    assert strands.num_strands == 2000
    bust = read_mesh(scene.gt_bust)
    assert np.allclose(bust.vertices, head["vertices"], atol=1e-6)
    json.loads((subject / "scene.json").read_text())


def _silhouette(cam, vertices, faces):
    uv, z = cam.project(vertices)
    assert np.all(z > 0)
    tri = np.round(uv[faces] * 16).astype(np.int32)  # 4 fractional bits (cv2 shift=4)
    sil = np.zeros((cam.height, cam.width), np.uint8)
    cv2.fillPoly(sil, list(tri), 1, lineType=cv2.LINE_8, shift=4)
    return sil.astype(bool)


def test_masks_and_depth_match_ground_truth(subject):
    scene = load_scene(subject)
    strands = read_strands(scene.gt_strands)
    bust = read_mesh(scene.gt_bust)
    for i, cam in enumerate(scene.cameras):
        hair = read_mask(scene.hair_mask_paths[i])
        bmask = read_mask(scene.bust_mask_paths[i])
        depth = np.load(subject / "gt" / "depth" / f"{i:03d}.npz")["depth"]
        assert hair.shape == bmask.shape == depth.shape == (128, 128)
        assert 0 <= hair.min() and hair.max() <= 1 and np.all(hair + bmask <= 1 + 2.5 / 255)
        assert (hair > 0.5).sum() > 200 and (bmask > 0.5).sum() > 20
        # visible ground-truth points: no nearer surface at their pixel (depth is the mean
        # z of the pixel's hits, so a 5 mm slack admits points within the front hair layer)
        uv, z = cam.project(strands.points)
        px = np.round(uv).astype(int)
        ok = np.all((px >= 0) & (px < 128), axis=1)
        px, z = px[ok], z[ok]
        visible = z <= depth[px[:, 1], px[:, 0]] + 0.005
        assert visible.sum() > 2000 and (~visible).sum() > 2000
        # dense hair: a visible point's pixel is mostly hair (> 0.5 coverage)
        frac = (hair[px[visible, 1], px[visible, 0]] > 0.5).mean()
        assert frac >= 0.95, (i, frac)
        # bust mask vs the rasterised projected bust mesh
        sil = _silhouette(cam, bust.vertices, bust.faces)
        b = bmask > 0.5
        assert (b & sil).sum() >= 0.99 * b.sum(), (i, (b & ~sil).sum(), b.sum())
        covered = (hair + bmask) > 0.5
        assert (sil & covered).sum() >= 0.98 * sil.sum(), (i, (sil & ~covered).sum(), sil.sum())
        assert np.all(np.isinf(depth[(hair == 0) & (bmask == 0)]))
        # depth of pure-bust pixels equals the z of the mesh there: check the nearest vertex z range
        zb = cam.project(bust.vertices)[1]
        d = depth[bmask > 0.99]
        assert d.min() >= zb.min() - 1e-3 and d.max() <= zb.max() + 1e-3


def test_generate_is_deterministic_and_seeded(tmp_path):
    a = generate_subject(tmp_path / "a", SyntheticSubjectConfig(**TINY, seed=5))
    b = generate_subject(tmp_path / "b", SyntheticSubjectConfig(**TINY, seed=5))
    c = generate_subject(tmp_path / "c", SyntheticSubjectConfig(**TINY, seed=6))
    rel = ["images/000.png", "images/001.png", "masks/hair/001.png", "masks/bust/000.png", "gt/strands.hair",
           "gt/bust.obj", "cameras.npz"]
    for r in rel:
        assert (a / r).read_bytes() == (b / r).read_bytes(), r
    assert np.array_equal(np.load(a / "gt/depth/001.npz")["depth"], np.load(b / "gt/depth/001.npz")["depth"])
    assert (a / "scene.json").read_text() == (b / "scene.json").read_text()
    assert (a / "images/000.png").read_bytes() != (c / "images/000.png").read_bytes()
    assert not np.array_equal(np.load(a / "gt/head.npz")["betas"], np.load(c / "gt/head.npz")["betas"])
    with pytest.raises(ValueError, match="already holds a scene"):
        generate_subject(a, SyntheticSubjectConfig(**TINY, seed=5))
    assert generate_subject(a, SyntheticSubjectConfig(**TINY, seed=5), overwrite=True) == a


def test_h3ds_layout(tmp_path):
    from hairlib.io.h3ds import load_h3ds

    root = generate_subject(tmp_path / "h", SyntheticSubjectConfig(**TINY, seed=1), layout="h3ds")
    scene = load_h3ds(root)
    assert scene.num_views == 2
    h = scene.meta["h3ds"]
    assert len(h["landmark_names"]) == 68 and h["landmarks"].shape == (68, 3)
    lmk = np.load(root / "gt" / "head.npz")["landmarks3d"]
    assert np.max(np.linalg.norm(h["landmarks"] - lmk, axis=1)) < 0.006  # nearest vertex of each landmark
    face = h["regions"]["face"]
    verts = np.load(root / "gt" / "head.npz")["vertices"]
    assert 100 < len(face) < 0.3 * len(verts) and np.all(verts[face, 2] > verts[:, 2].mean())
    person = read_mask(scene.meta["person_mask_paths"][0])
    assert person.max() == 1.0 and person.mean() > 0.2
    assert np.allclose(scene.cameras[0].project(lmk)[0], _gt_cameras(root)[0].project(lmk)[0], atol=1e-3)


def _gt_cameras(root):
    from hairlib.synth.subject import build_subject

    return build_subject(SyntheticSubjectConfig(**TINY, seed=1)).cameras


def test_config_validation(tmp_path):
    for bad in ({"style": "dreadlocks"}, {"length": 0.3}, {"num_views": 0}, {"layout": "spiral"},
                {"hair_color": "green"}, {"shape_std": -1.0}, {"strand_radius": 0.0}):
        with pytest.raises(ValueError, match="synth/subject.py"):
            generate_subject(tmp_path / "x", SyntheticSubjectConfig(**(TINY | bad)))
    with pytest.raises(ValueError, match="layout"):
        generate_subject(tmp_path / "x", SyntheticSubjectConfig(**TINY), layout="colmap")
