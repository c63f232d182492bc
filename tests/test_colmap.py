"""COLMAP structure from motion (pycolmap, CPU) and scene normalisation of a synthetic orbit video.

The end-to-end check (issue #4): the video path skips the blurred frames, registers >= 90% of the
selected ones, and after a Sim(3) (Umeyama) alignment of the SfM camera centres to the true ones
reaches a median rotation error under 1 deg and a median camera-centre error under 1% of the
orbit radius. The video is rendered once per session (shared with tests/test_frames.py).
"""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from hairlib.io.images import read_image, read_mask, write_image
from hairlib.io.scene import load_scene
from hairlib.io.scene_types import Camera
from hairlib.preprocess.colmap import camera_to_opencv, run_sfm, sequential_pairs
from hairlib.preprocess.normalise import build_video_scene, normalise_scene
from hairlib.geometry.rigs import intrinsics, look_at
from hairlib.synth.video import cached_orbit_video


def umeyama(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Similarity (s, R, t) minimising |dst - (s R src + t)|^2 (Umeyama 1991); src, dst (N, 3)."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    S, D = src - mu_s, dst - mu_d
    U, sig, Vt = np.linalg.svd(D.T @ S / len(src))
    E = np.eye(3)
    E[2, 2] = np.sign(np.linalg.det(U @ Vt))
    R = U @ E @ Vt
    s = float(np.trace(np.diag(sig) @ E) / ((S**2).sum() / len(src)))
    return s, R, mu_d - s * R @ mu_s


def rotation_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(Ra @ Rb.T) - 1) / 2, -1, 1))))


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    root = os.environ.get("HAIRLIB_VIDEO_CACHE") or tmp_path_factory.getbasetemp()
    return cached_orbit_video(root)


@pytest.fixture(scope="module")
def built(video, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("video_scene")
    scene = build_video_scene(video.frames_dir, tmp / "scene", num_frames=32, work_dir=tmp / "work")
    src = [v["source_frame"] for v in scene.meta["views"]]
    return scene, src, tmp


def test_registration_and_camera_accuracy(video, built):
    scene, src, tmp = built
    n_sel = scene.meta["sfm"]["num_frames"]
    assert n_sel == 32 and not set(src) & set(video.blurred)  # the 4 blurred frames were skipped
    assert scene.num_views >= 0.9 * n_sel
    true = [video.cameras[i] for i in src]
    s, Ra, ta = umeyama(np.stack([c.center for c in scene.cameras]), np.stack([c.center for c in true]))
    centres = s * np.stack([c.center for c in scene.cameras]) @ Ra.T + ta
    c_err = np.linalg.norm(centres - np.stack([c.center for c in true]), axis=1)
    r_err = [rotation_deg(c.R @ Ra.T, t.R) for c, t in zip(scene.cameras, true)]
    assert np.median(r_err) < 1.0, r_err
    assert np.median(c_err) < 0.01 * video.orbit_radius, c_err
    f_true = video.cameras[0].K[0, 0]
    # focal length (not an issue target; SIMPLE_RADIAL trades it against k1 on a 240-deg orbit):
    # measured 3-5.6 % off across renderer versions and COLMAP's non-deterministic threads
    assert abs(scene.cameras[0].K[0, 0] / f_true - 1) < 0.08


def test_scene_folder_and_normalisation(video, built):
    scene, src, tmp = built
    again = load_scene(scene.root)
    assert again.num_views == scene.num_views
    assert again.meta["sfm_to_metres"] is None and again.meta["source"] == "video"
    assert again.meta["scene_units"] == "sfm" and "ground_truth" not in again.meta  # no truth_dir given
    assert (tmp / "work" / "colmap" / "sparse" / "cameras.bin").is_file()
    assert len(again.meta["sharpness_log"]["frame"]) == video.config.num_frames
    w, h = scene.cameras[0].width, scene.cameras[0].height
    assert read_image(scene.image_paths[0]).shape == (h, w, 3)
    # the unit sphere, mapped to the true (metric) frame, holds the head centre
    true = [video.cameras[i] for i in src]
    s, Ra, ta = umeyama(np.stack([c.center for c in scene.cameras]), np.stack([c.center for c in true]))
    S = scene.scale_mat
    centre_m = s * Ra @ S[:3, 3] + ta
    radius_m = s * S[0, 0]
    assert np.linalg.norm(centre_m - video.head_center) < radius_m
    assert 0.12 < radius_m < 0.6, radius_m
    # with person masks the sphere is tighter around the subject
    masks = [read_mask(video.masks_dir / f"{i:05d}.png") for i in src]
    masks = [cv2.resize(m, (c.width, c.height), interpolation=cv2.INTER_LINEAR) for m, c in zip(masks, scene.cameras)]
    pts = _sparse_points(tmp / "work" / "colmap" / "undistorted" / "sparse")
    S2 = normalise_scene(pts, scene.cameras, masks)
    c2 = s * Ra @ S2[:3, 3] + ta
    r2 = s * S2[0, 0]
    assert np.linalg.norm(c2 - video.head_center) < 0.5 * r2 and 0.12 < r2 < 0.45, (c2, r2)


def _sparse_points(path) -> np.ndarray:
    import pycolmap

    rec = pycolmap.Reconstruction(path)
    return np.array([p.xyz for p in rec.points3D.values()])


def test_normalise_scene_synthetic_sphere():
    rng = np.random.default_rng(0)
    c, r = np.array([0.1, -0.2, 0.3]), 0.2
    d = rng.normal(size=(800, 3))
    pts = c + r * d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0.5, 1.0, (800, 1)) ** (1 / 3)
    background = c + rng.uniform(-3, 3, (400, 3))
    background = background[np.linalg.norm(background - c, axis=1) > 1.5]
    K = intrinsics(200, 150, 50.0)
    cams = []
    for az in np.radians(np.arange(0, 360, 30)):
        R, t = look_at(c + 1.0 * np.array([np.sin(az), 0.1, np.cos(az)]), c)
        cams.append(Camera(K=K, R=R, t=t, width=200, height=150))
    masks = []
    for cam in cams:  # the silhouette of the sphere: a disc around the projected centre
        uv, z = cam.project(c)
        rad = cam.K[0, 0] * np.tan(np.arcsin(r / z))
        m = np.zeros((150, 200), np.float32)
        cv2.circle(m, (int(round(uv[0])), int(round(uv[1]))), int(rad), 1.0, -1)
        masks.append(m)
    S = normalise_scene(np.concatenate([pts, background]), cams, masks, margin=1.0)
    assert np.linalg.norm(S[:3, 3] - c) < 0.02 and 0.8 * r < S[0, 0] < 1.1 * r
    with pytest.raises(ValueError, match="only .* sparse points lie on the subject"):
        normalise_scene(background, cams, masks)
    with pytest.raises(ValueError, match="2 masks for 12 cameras"):
        normalise_scene(pts, cams, masks[:2])


def test_textureless_and_too_few_frames(video, tmp_path):
    grey = tmp_path / "grey"
    for i in range(10):
        write_image(grey / f"{i:03d}.png", np.full((240, 320, 3), 128, np.uint8))
    with pytest.raises(ValueError, match=r"grey: structure from motion found no reconstruction.*texture"):
        run_sfm(grey, tmp_path / "w1", matcher="exhaustive")
    # 8 textured frames + 9 grey ones: at most 8 of 17 register, under half
    mixed = tmp_path / "mixed"
    for i in range(8):
        write_image(mixed / f"{i:03d}.png", read_image(video.frames_dir / f"{i:05d}.png"))
    for i in range(8, 17):
        write_image(mixed / f"{i:03d}.png", np.full((240, 320, 3), 128, np.uint8))
    with pytest.raises(ValueError, match=r"only \d+ of 17 frames registered.*at least half.*try"):
        run_sfm(mixed, tmp_path / "w2", matcher="sequential", overlap=4)


def test_camera_conversion_and_pairs():
    import pycolmap

    cam = pycolmap.Camera.create_from_model_name(1, "PINHOLE", 300.0, 320, 240)
    cam.params = [300.0, 310.0, 160.0, 120.0]
    pose = pycolmap.Rigid3d()
    ours = camera_to_opencv(cam, pose, "test")
    X = np.array([0.05, -0.02, 1.0])
    uv_colmap = np.asarray(cam.img_from_cam(X[None])).reshape(-1)  # top-left pixel centre at (0.5, 0.5)
    uv_ours, _ = ours.project(X)
    assert np.allclose(uv_ours, uv_colmap - 0.5)
    assert sequential_pairs(["a", "b", "c", "d"], 1) == [("a", "b"), ("a", "d"), ("b", "c"), ("c", "d")]
    assert ("a", "d") not in sequential_pairs(["a", "b", "c", "d"], 1, loop=False)
