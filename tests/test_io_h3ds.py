"""H3DS layout (mm on disk, metres in memory), plus mesh and point-cloud writers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from hairlib.io.cameras import compose_projection, normalisation_from_sphere
from hairlib.io.h3ds import load_h3ds, write_h3ds
from hairlib.io.images import write_mask
from hairlib.io.meshes import read_mesh, write_mesh, write_points_ply
from hairlib.io.scene import describe_scene
from hairlib.io.scene_types import Camera

W, H = 56, 40
HEAD_C = np.array([0.0, 1.6, 0.05])  # metres


def look_at(center: np.ndarray, target: np.ndarray, K: np.ndarray) -> Camera:
    z = (target - center) / np.linalg.norm(target - center)
    x = np.cross(z, [0.0, -1.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z])
    return Camera(K=K, R=R, t=-R @ center, width=W, height=H)


def make_subject(n: int = 3):
    head = trimesh.creation.icosphere(subdivisions=1, radius=0.1)
    verts = np.asarray(head.vertices) + HEAD_C
    K = np.array([[60.0, 0, 27.5], [0, 64.0, 19.5], [0, 0, 1]])
    cams, imgs, masks = [], [], []
    vv, uu = np.mgrid[0:H, 0:W]
    for i in range(n):
        a = 0.5 * i
        cam = look_at(HEAD_C + 0.5 * np.array([np.sin(a), 0.1, np.cos(a)]), HEAD_C, K)
        cams.append(cam)
        imgs.append(np.full((H, W, 3), 40 * i + 30, np.uint8))
        (u0, v0), _ = cam.project(HEAD_C)
        masks.append(((uu - u0) ** 2 + (vv - v0) ** 2 < 100).astype(np.float32))
    landmarks = {"nose_tip": 3, "left_eye": 7, "right_eye": 11}
    regions = {"face": np.arange(0, 20), "nose": np.array([3, 5])}
    return imgs, cams, verts, np.asarray(head.faces), landmarks, regions, masks


@pytest.fixture
def subject(tmp_path: Path) -> Path:
    imgs, cams, verts, faces, lms, regs, masks = make_subject()
    write_h3ds(tmp_path / "h", imgs, cams, verts, faces, lms, regs, masks)
    return tmp_path / "h"


def test_round_trip_recovers_metres(subject: Path) -> None:
    imgs, cams, verts, faces, lms, regs, masks = make_subject()
    sc = load_h3ds(subject)
    assert sc.names == ["0000", "0001", "0002"]
    assert [p.name for p in sc.image_paths] == ["img_0000.jpg", "img_0001.jpg", "img_0002.jpg"]
    assert [p.name for p in sc.meta["person_mask_paths"]] == ["mask_0000.png", "mask_0001.png", "mask_0002.png"]
    assert sc.hair_mask_paths is None and sc.meta["units"] == "m"
    X = HEAD_C + np.array([0.03, -0.02, 0.01])  # metres
    with np.load(subject / "cameras.npz") as z:
        world_mats = [z[f"world_mat_{i}"] for i in range(3)]
        S_mm = z["scale_mat_0"]
    for cam, ref, P_mm in zip(sc.cameras, cams, world_mats):
        np.testing.assert_allclose(cam.t, ref.t, atol=1e-12)
        np.testing.assert_allclose(cam.R, ref.R, atol=1e-12)
        uv, z = cam.project(X)
        uv_ref, _ = ref.project(X)
        np.testing.assert_allclose(uv, uv_ref, atol=1e-9)
        # the file is in mm: the same point in mm through the raw world_mat gives the same pixel
        h = P_mm @ np.append(1000.0 * X, 1.0)
        np.testing.assert_allclose(h[:2] / h[2], uv, atol=1e-9)
        assert 0.3 < z < 0.7  # metres, not mm
    # scale_mat: metres in memory, mm on disk; unit sphere = head sphere x 1.1
    np.testing.assert_allclose(sc.scale_mat[:3, 3], HEAD_C, atol=1e-12)
    np.testing.assert_allclose(sc.scale_mat[0, 0], 0.11, rtol=1e-9)
    np.testing.assert_allclose(S_mm[:3, :4], 1000.0 * sc.scale_mat[:3, :4], rtol=1e-12)
    assert sc.meta["h3ds"]["scale_mat_from"] == "cameras.npz"


def test_mesh_landmarks_regions_mm_to_m(subject: Path) -> None:
    _, _, verts, faces, lms, regs, _ = make_subject()
    raw = read_mesh(subject / "full_head.obj")
    np.testing.assert_allclose(raw.vertices, 1000.0 * verts, rtol=1e-8)  # file is mm
    np.testing.assert_array_equal(raw.faces, faces)
    info = load_h3ds(subject).meta["h3ds"]
    assert info["head_mesh"] == subject / "full_head.obj" and info["mesh_units"] == "mm"
    assert info["landmark_names"] == ["nose_tip", "left_eye", "right_eye"]
    np.testing.assert_array_equal(info["landmark_vertex_ids"], [3, 7, 11])
    np.testing.assert_allclose(info["landmarks"], verts[[3, 7, 11]], atol=1e-9)  # metres
    assert np.allclose(np.linalg.norm(info["landmarks"] - HEAD_C, axis=1), 0.1)
    assert sorted(info["regions"]) == ["face", "nose"]
    np.testing.assert_array_equal(info["regions"]["nose"], [3, 5])
    assert (subject / "landmarks.txt").read_text().splitlines()[0] == "nose_tip 3"
    summary = describe_scene(load_h3ds(subject))
    assert summary["h3ds"]["landmarks"] == 3 and summary["h3ds"]["regions"] == ["face", "nose"]
    assert summary["masks"]["person"] and not summary["masks"]["hair"]


def test_hand_written_mm_camera(tmp_path: Path, subject: Path) -> None:
    # world_mat with R = I, t = (0, 0, 500) mm: a point at 1 cm right of the axis, 500 mm away
    K = np.array([[600.0, 0, 27.5], [0, 650.0, 19.5], [0, 0, 1]])
    with open(subject / "cameras.npz", "wb") as f:
        np.savez(f, **{f"world_mat_{i}": compose_projection(K, np.eye(3), [0, 0, 500.0]) for i in range(3)})
    sc = load_h3ds(subject)
    np.testing.assert_allclose(sc.cameras[0].t, [0, 0, 0.5])
    uv, z = sc.cameras[1].project(np.array([0.01, -0.02, 0.0]))
    np.testing.assert_allclose(uv, [600 * 0.01 / 0.5 + 27.5, 650 * -0.02 / 0.5 + 19.5])
    assert np.isclose(z, 0.5)
    assert sc.meta["h3ds"]["scale_mat_from"] == "full_head.obj bounding sphere"
    np.testing.assert_allclose(sc.scale_mat[:3, 3], HEAD_C, atol=1e-6)


def _edit_npz(d: Path, fn) -> None:
    with np.load(d / "cameras.npz") as z:
        data = {k: z[k].copy() for k in z.files}
    fn(data)
    with open(d / "cameras.npz", "wb") as f:
        np.savez(f, **data)


@pytest.mark.parametrize(
    "mutate, words",
    [
        (lambda d: (d / "mask" / "mask_0001.png").unlink(), ["mask_0001.png", "missing"]),
        (lambda d: (d / "image" / "img_0001.jpg").unlink(), ["img_0001.jpg", "missing"]),
        (lambda d: write_mask(d / "mask" / "mask_0004.png", np.ones((H, W))), ["mask_0004.png", "extra"]),
        (lambda d: write_mask(d / "mask" / "mask_0002.png", np.ones((H, W + 1))), ["mask_0002.png", "img_0002.jpg", "57x40"]),
        (lambda d: write_mask(d / "mask" / "mask_0000.png", np.zeros((H, W))), ["mask_0000.png", "empty"]),
        (lambda d: _edit_npz(d, lambda z: z.pop("world_mat_2")), ["img_0002.jpg", "world_mat_2"]),
        (lambda d: _edit_npz(d, lambda z: z.update(world_mat_3=z["world_mat_0"])), ["cameras.npz", "world_mat_3"]),
        (lambda d: _edit_npz(d, lambda z: z["world_mat_1"].__setitem__((0, 0), np.nan)), ["cameras.npz", "world_mat_1"]),
        (lambda d: _edit_npz(d, lambda z: z["scale_mat_2"].__setitem__((1, 1), 3.0)), ["cameras.npz", "scale_mat_2"]),
        (lambda d: (d / "landmarks.txt").write_text("nose_tip 3\nleft_eye x\n"), ["landmarks.txt", "line 2"]),
        (lambda d: (d / "landmarks.txt").write_text("nose_tip 100000\n"), ["landmarks.txt", "out of range"]),
        (lambda d: (d / "regions" / "ear.txt").write_text("1\n2.5\n"), ["ear.txt", "line 2"]),
        (lambda d: (d / "full_head.obj").unlink(), ["full_head.obj", "not found"]),
        (lambda d: (d / "full_head.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n"), ["full_head.obj", "line 4"]),
        (lambda d: (d / "full_head.obj").write_text("v 0 0 0\nv 1 0 0\nf 1 2 3\n"), ["full_head.obj", "line 3", "out of range"]),
        (lambda d: (d / "image" / "img_0000.jpg").write_bytes(b"\xff\xd8 broken"), ["img_0000.jpg", "corrupt"]),
    ],
)
def test_h3ds_errors_name_the_file(subject: Path, mutate, words) -> None:
    mutate(subject)
    with pytest.raises(ValueError) as e:
        load_h3ds(subject)
    for w in words:
        assert w in str(e.value), str(e.value)


def test_mesh_uv_order_and_ply(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    v = rng.normal(size=(12, 3))
    f = rng.permutation(np.arange(12))[:9].reshape(3, 3)  # faces skip vertices on purpose
    uv = rng.uniform(size=(12, 2))
    write_mesh(tmp_path / "m.obj", v, f, uv)
    m = read_mesh(tmp_path / "m.obj")
    np.testing.assert_allclose(m.vertices, v, rtol=1e-8)  # unreferenced vertices kept, order kept
    np.testing.assert_array_equal(m.faces, f)
    np.testing.assert_allclose(m.visual.uv, uv, atol=1e-8)
    with pytest.raises(ValueError, match="out of range"):
        write_mesh(tmp_path / "bad.obj", v, f + 10)
    write_points_ply(tmp_path / "p.ply", v, colors=np.full((12, 3), 0.5), normals=v)
    pc = trimesh.load(tmp_path / "p.ply")
    np.testing.assert_allclose(pc.vertices, v, rtol=1e-6, atol=1e-6)
    assert (tmp_path / "p.ply").stat().st_size > 12 * 27
    sphere = normalisation_from_sphere(np.zeros(3), 1.0)
    assert np.allclose(sphere, np.eye(4))


def test_write_h3ds_validates_before_writing(tmp_path: Path) -> None:
    imgs, cams, verts, faces, lms, regs, masks = make_subject()
    with pytest.raises(ValueError, match="mask_0001.png"):
        write_h3ds(tmp_path / "x", imgs, cams, verts, faces, lms, regs, [masks[0], masks[1][:-1], masks[2]])
    with pytest.raises(ValueError, match="landmarks.txt"):
        write_h3ds(tmp_path / "x", imgs, cams, verts, faces, {"tip": len(verts)}, regs, masks)
    assert not (tmp_path / "x").exists()
