"""The H3DS protocol (h3ds toolkit) on synthetic subjects written in the H3DS layout, known answers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("h3ds", reason="the h3ds toolkit is not installed (make venv installs it with --no-deps)")

from hairlib.geometry.rigs import intrinsics, look_at  # noqa: E402
from hairlib.io.h3ds import write_h3ds  # noqa: E402
from hairlib.io.meshes import write_mesh  # noqa: E402
from hairlib.io.scene_types import Camera  # noqa: E402
from hairlib.metrics.h3ds import (H3DS_LANDMARKS, H3DSEvalConfig, evaluate_h3ds,  # noqa: E402
                                  load_h3ds_ground_truth, six_landmarks)


def _write_subject(root: Path, verts_m: np.ndarray, faces: np.ndarray, landmarks: dict, face_ids: np.ndarray) -> Path:
    """Two blank views around the mesh in the H3DS layout (millimetres on disk)."""
    c = verts_m.mean(0)
    K = intrinsics(64, 64, 30.0)
    cams, imgs, masks = [], [], []
    for d in ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0)):
        R, t = look_at(c + 1.0 * np.asarray(d), c)
        cams.append(Camera(K=K, R=R, t=t, width=64, height=64))
        imgs.append(np.full((64, 64, 3), 128, np.uint8))
        m = np.zeros((64, 64))
        m[16:48, 16:48] = 1.0
        masks.append(m)
    write_h3ds(root, imgs, cams, verts_m, faces, landmarks, {"face": face_ids}, masks)
    return root


def _sphere_subject(root: Path, radius_m: float = 0.1):
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=3, radius=radius_m)
    v = np.asarray(s.vertices) + np.array([0.0, 1.6, 0.05])
    # six landmark vertices in three antipodal pairs: their centroid is the sphere's centre
    dirs = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    ids = [int(np.argmax(np.asarray(s.vertices) @ d)) for d in dirs]
    lms = dict(zip(H3DS_LANDMARKS, ids))
    # the whole sphere is the "face" region, so ICP has nothing to slide along
    return _write_subject(root, v, np.asarray(s.faces), lms, np.arange(len(v))), v, s.faces


def _head_subject(root: Path):
    from hairlib.head import template_head
    from hairlib.synth.subject import face_region

    head = template_head()
    v = head.v_template
    lmk = head.landmarks(v)
    nearest = np.argmin(((lmk[:, None] - v[None]) ** 2).sum(-1), axis=1)
    lms = {f"lmk{k:02d}": int(j) for k, j in enumerate(nearest)}
    return _write_subject(root, v, head.f, lms, face_region(v, head.f, lmk)), v, head.f, lmk


def _rotation(axis, deg):
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(np.radians(deg) * np.asarray(axis, float) / np.linalg.norm(axis)).as_matrix()


def test_sphere_perfect_and_scaled_rigid(tmp_path: Path) -> None:
    root, v, f = _sphere_subject(tmp_path / "sphere")
    gt_v, gt_f, gt_lm, face = load_h3ds_ground_truth(root)
    c = gt_v.mean(0)
    perfect = evaluate_h3ds(gt_v, gt_lm, gt_v, gt_f, gt_lm, face)
    for region in ("face", "full_head"):
        assert perfect[region]["chamfer_gt_pred_mm"] < 1e-6 and perfect[region]["chamfer_pred_gt_mm"] < 1e-6
    # scaled by 1 % about the centre: every vertex moves 1 % of the 100 mm radius = 1 mm
    scaled = c + 1.01 * (gt_v - c)
    lm_scaled = {k: c + 1.01 * (p - c) for k, p in gt_lm.items()}
    rigid = evaluate_h3ds(scaled, lm_scaled, gt_v, gt_f, gt_lm, face, H3DSEvalConfig(scale=False))
    for region in ("face", "full_head"):
        assert rigid[region]["chamfer_gt_pred_mm"] == pytest.approx(1.0, abs=1e-3)
        assert rigid[region]["chamfer_pred_gt_mm"] == pytest.approx(1.0, abs=1e-3)
    # the toolkit's default alignment fits a similarity, which undoes the scale
    sim = evaluate_h3ds(scaled, lm_scaled, gt_v, gt_f, gt_lm, face)
    assert sim["full_head"]["chamfer_mm"] < 1e-3


def test_head_subject_perfect_moved_and_scaled(tmp_path: Path) -> None:
    root, v, f, lmk = _head_subject(tmp_path / "head")
    gt_v, gt_f, gt_lm, face = load_h3ds_ground_truth(root)
    assert set(gt_lm) == set(H3DS_LANDMARKS)
    # the six landmarks derived from iBUG-68: eye centres, nose tip / base, mouth corners
    assert np.allclose(gt_lm["nose_tip"], gt_v[np.argmin(((gt_v - lmk[30] * 1000) ** 2).sum(1))])
    assert gt_lm["right_eye"][0] * gt_lm["left_eye"][0] < 0  # on either side of the mid-plane
    perfect = evaluate_h3ds(gt_v, gt_lm, gt_v, gt_f, gt_lm, face)
    assert perfect["full_head"]["chamfer_mm"] < 1e-6 and perfect["face"]["chamfer_gt_pred_mm"] < 1e-6
    # the toolkit's face row measures pred -> gt from the whole prediction to the face cut
    from scipy.spatial import cKDTree

    expect = cKDTree(gt_v[face]).query(gt_v)[0].mean()
    assert perfect["face"]["chamfer_pred_gt_mm"] == pytest.approx(expect, rel=1e-6) and expect > 10.0
    assert perfect["face"]["num_gt_vertices"] == len(face) < perfect["full_head"]["num_gt_vertices"] == len(gt_v)
    # a prediction rotated by 10 deg, moved 20 mm and scaled 1 %: the landmark alignment and ICP
    # (similarity, the toolkit's default) bring it back onto the ground truth
    R, t, c = _rotation([0.2, 1.0, 0.1], 10.0), np.array([20.0, -5.0, 8.0]), gt_v.mean(0)
    move = lambda x: (1.01 * (np.asarray(x) - c)) @ R.T + c + t  # noqa: E731
    res = evaluate_h3ds(move(gt_v), {k: move(p) for k, p in gt_lm.items()}, gt_v, gt_f, gt_lm, face)
    assert res["full_head"]["chamfer_mm"] < 0.05 and res["face"]["chamfer_gt_pred_mm"] < 0.05
    # the rigid variant keeps the 1 % scale: the error stays of the order of 1 % of the vertices'
    # distance to the centre (the exact value is the sphere test's; here the rigid fit shifts the head)
    rig = evaluate_h3ds(move(gt_v), {k: move(p) for k, p in gt_lm.items()}, gt_v, gt_f, gt_lm, face,
                        H3DSEvalConfig(scale=False))
    bound = 0.01 * np.linalg.norm(gt_v - c, axis=1).mean()
    assert 0.3 * bound < rig["full_head"]["chamfer_gt_pred_mm"] < 2.0 * bound


def test_missing_landmarks_named(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="landmarks.txt"):
        six_landmarks(["a", "b"], np.zeros((2, 3)), str(tmp_path / "landmarks.txt"))


def test_rule_entry_on_h3ds_subject(tmp_path: Path) -> None:
    """h3ds_eval: predicted hair + bust surfaces in metres, landmarks from the head fit's head.obj."""
    from hairlib.pipeline.h3ds import h3ds_eval

    root, v, f, lmk = _head_subject(tmp_path / "subject")
    head_dir = tmp_path / "head"
    head_dir.mkdir()
    write_mesh(head_dir / "head.obj", v, f)
    (head_dir / "transform.json").write_text('{"scene_units": "m", "scene_to_metres": 1.0}')
    # "hair": a small patch on top of the head, away from the face; "bust" the head itself
    top = v[v[:, 1] > np.quantile(v[:, 1], 0.95)]
    import trimesh

    hull = trimesh.convex.convex_hull(top + np.array([0.0, 0.01, 0.0]))
    hull.export(tmp_path / "hair.ply")
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "bust.ply")
    df = h3ds_eval(root, [tmp_path / "hair.ply", tmp_path / "bust.ply"], head_dir, "s", "coarse",
                   tmp_path / "out.csv")
    back = pd.read_csv(tmp_path / "out.csv")
    assert list(back.region) == ["face", "full_head"]
    face_row = back.set_index("region").loc["face"]
    # every ground-truth vertex is in the prediction: gt -> pred is 0; the hair patch adds pred -> gt
    assert face_row.chamfer_gt_pred_mm < 1e-3
    full = back.set_index("region").loc["full_head"]
    assert full.chamfer_gt_pred_mm < 1e-3 and full.chamfer_pred_gt_mm > 0.0
    assert int(full.num_pred_vertices) == len(v) + len(hull.vertices)
    assert len(df) == 2
