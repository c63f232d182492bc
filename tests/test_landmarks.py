"""Landmarks: container + I/O, provided files, synthetic projection with occlusion, preview, mediapipe table."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hairlib.io.scene_types import Camera, Scene
from hairlib.preprocess.landmarks import (
    MEDIAPIPE_TO_IBUG68, Landmarks, detect_mediapipe, landmarks_preview, load_landmarks, read_provided,
    save_landmarks, synthetic_landmarks,
)


def _look_at(center: np.ndarray, target: np.ndarray, f: float = 300.0, size: int = 200) -> Camera:
    z = (target - center) / np.linalg.norm(target - center)
    x = np.cross(z, [0.0, -1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    K = np.array([[f, 0, (size - 1) / 2], [0, f, (size - 1) / 2], [0, 0, 1]])
    return Camera(K, R, -R @ center, size, size)


def test_save_load_roundtrip(tmp_path, rng):
    pts = rng.random((3, 68, 2)) * 100
    conf = rng.random((3, 68))
    lmk = Landmarks(pts, conf, [True, False, True], ["000", "001", "002"], "test")
    assert np.isnan(lmk.points[1]).all() and (lmk.confidence[1] == 0).all()
    save_landmarks(tmp_path, lmk)
    back = load_landmarks(tmp_path)
    assert np.allclose(back.points[[0, 2]], pts[[0, 2]]) and np.array_equal(back.has_face, lmk.has_face)
    assert back.names == lmk.names and back.backend == "test"
    rec = json.loads((tmp_path / "001.json").read_text())
    assert rec["has_face"] is False and rec["points"] is None
    assert len(json.loads((tmp_path / "002.json").read_text())["points"]) == 68
    with pytest.raises(ValueError, match="confidence"):
        Landmarks(pts, conf + 2, [True] * 3)


def test_provided_backend(tmp_path, rng):
    pts = rng.random((68, 2)) * 50
    (tmp_path / "000.txt").write_text("\n".join(f"{x} {y} 0.5" for x, y in pts))
    np.save(tmp_path / "002.npy", pts)
    lmk = read_provided(tmp_path, ["000", "001", "002"])
    assert list(lmk.has_face) == [True, False, True]
    assert np.allclose(lmk.points[0], pts) and np.allclose(lmk.confidence[0], 0.5) and np.allclose(lmk.confidence[2], 1)
    (tmp_path / "000.txt").write_text("1 2\nfoo bar\n")
    with pytest.raises(ValueError, match=r"000\.txt: line 2"):
        read_provided(tmp_path, ["000"])
    (tmp_path / "000.txt").write_text("1 2\n")
    with pytest.raises(ValueError, match=r"000\.txt: view 000: expected 68"):
        read_provided(tmp_path, ["000"])


def test_synthetic_projection_noise_and_occlusion(tmp_path):
    import trimesh

    from hairlib.io.meshes import write_mesh

    # landmarks on the front of a 10 cm sphere; one camera in front, one behind
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    ang = np.linspace(-0.6, 0.6, 68)
    X = 0.1 * np.stack([np.sin(ang), 0.3 * np.cos(3 * ang), np.cos(ang)], 1)
    X /= np.linalg.norm(X, axis=1, keepdims=True) / 0.1
    (tmp_path / "gt").mkdir()
    np.savez(tmp_path / "gt" / "head.npz", landmarks3d=X)
    write_mesh(tmp_path / "gt" / "bust.obj", sphere.vertices, sphere.faces)
    cams = [_look_at(np.array([0, 0, 0.8]), np.zeros(3)), _look_at(np.array([0, 0, -0.8]), np.zeros(3)),
            _look_at(np.array([0.8, 0, 0.0]), np.zeros(3))]
    scene = Scene(["000", "001", "002"], cams, [tmp_path / "x.png"] * 3, root=tmp_path)
    exact = synthetic_landmarks(scene, noise_px=0.0, min_visible=10)
    assert list(exact.has_face) == [True, False, True]
    assert np.allclose(exact.points[0], cams[0].project(X)[0], atol=1e-9) and (exact.confidence[0] == 1).all()
    # the side camera sees only the half of the points on its side (x > 0), up to the occluding contour
    side_vis = exact.confidence[2] > 0
    assert side_vis[X[:, 0] > 0.02].all() and not side_vis[X[:, 0] < -0.02].any()
    noisy = synthetic_landmarks(scene, noise_px=2.0, seed=1, min_visible=10)
    d = noisy.points[0] - exact.points[0]
    assert 1.5 < d.std() < 2.5
    again = synthetic_landmarks(scene, noise_px=2.0, seed=1, min_visible=10)
    assert np.array_equal(again.points[0], noisy.points[0])


def test_preview_draws_and_mediapipe_table(tmp_path):
    img = np.zeros((64, 80, 3), np.uint8)
    pts = np.stack([np.linspace(10, 70, 68), np.full(68, 30.0)], 1)
    conf = np.ones(68)
    conf[:10] = 0
    out = landmarks_preview(img, pts, conf)
    assert out.shape == img.shape and out.dtype == np.uint8
    assert out[30, 40, 1] > 200 and img.max() == 0  # green dot, input untouched
    assert out[30, 12, 0] > 0 or out[29, 12, 0] > 0 or out[31, 12, 0] > 0  # hollow red at conf 0
    assert len(MEDIAPIPE_TO_IBUG68) == 68 and len(set(MEDIAPIPE_TO_IBUG68)) == 68
    assert max(MEDIAPIPE_TO_IBUG68) < 468 and MEDIAPIPE_TO_IBUG68[8] == 152  # chin
    with pytest.raises(ValueError, match="venv"):
        detect_mediapipe([tmp_path / "a.png"], ["000"], venv=tmp_path / "novenv")
