"""Scene folder: write/load round trip (non-square images) and every loader error."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from hairlib.io.cameras import compose_projection, normalisation_from_sphere
from hairlib.io.images import read_image, read_mask, write_image, write_mask
from hairlib.io.scene import describe_scene, load_scene, validate_scene, write_scene
from hairlib.io.scene_types import Camera

W, H = 64, 48  # non-square


def look_at(center: np.ndarray, target: np.ndarray, K: np.ndarray) -> Camera:
    """OpenCV camera at ``center`` looking at ``target``, world +y up -> image y down."""
    z = target - center
    z = z / np.linalg.norm(z)
    x = np.cross(z, [0.0, -1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return Camera(K=K, R=R, t=-R @ center, width=W, height=H)


def make_views(n: int = 3):
    rng = np.random.default_rng(0)
    K = np.array([[70.0, 0, 30.5], [0, 75.0, 22.0], [0, 0, 1]])
    cams, imgs, hair, bust = [], [], [], []
    vv, uu = np.mgrid[0:H, 0:W]
    for i in range(n):
        a = 2 * np.pi * i / n
        cam = look_at(0.6 * np.array([np.sin(a), 0.0, np.cos(a)]), np.zeros(3), K)
        cams.append(cam)
        imgs.append(rng.integers(0, 256, (H, W, 3), dtype=np.uint8))
        (u0, v0), _ = cam.project(np.zeros(3))
        r2 = (uu - u0) ** 2 + (vv - v0) ** 2
        hair.append(np.clip(1.0 - r2 / 150.0, 0, 1).astype(np.float32))
        bust.append((r2 < 200).astype(np.float32))
    return imgs, cams, hair, bust


@pytest.fixture
def scene_dir(tmp_path: Path) -> Path:
    imgs, cams, hair, bust = make_views()
    S = normalisation_from_sphere(np.array([0.0, 0.01, 0.0]), 0.2)
    write_scene(tmp_path / "s", images=imgs, cameras=cams, hair_masks=hair, bust_masks=bust,
                scale_mat=S, meta={"source": "test", "generator": {"seed": 0}})
    return tmp_path / "s"


def test_round_trip_non_square(scene_dir: Path) -> None:
    imgs, cams, hair, bust = make_views()
    sc = load_scene(scene_dir, require_masks=True)
    assert sc.names == ["000", "001", "002"] and sc.num_views == 3
    for i in range(3):
        assert (sc.cameras[i].width, sc.cameras[i].height) == (64, 48)
        np.testing.assert_allclose(sc.cameras[i].K, cams[i].K, atol=1e-9)
        np.testing.assert_allclose(sc.cameras[i].R, cams[i].R, atol=1e-9)
        np.testing.assert_allclose(sc.cameras[i].t, cams[i].t, atol=1e-9)
        np.testing.assert_array_equal(read_image(sc.image_paths[i]), imgs[i])  # PNG is lossless
        assert np.abs(read_mask(sc.hair_mask_paths[i]) - hair[i]).max() <= 0.5 / 255 + 1e-6
        np.testing.assert_array_equal(read_mask(sc.bust_mask_paths[i]), bust[i])
        # the origin projects onto the principal point in every view
        (u, v), z = sc.cameras[i].project(np.zeros(3))
        assert np.allclose([u, v], [30.5, 22.0]) and np.isclose(z, 0.6)
    np.testing.assert_allclose(sc.scale_mat[:3, 3], [0, 0.01, 0])
    assert sc.meta["units"] == "m" and sc.meta["generator"] == {"seed": 0}
    assert sc.gt_strands is None and sc.gt_bust is None
    info = describe_scene(sc)
    json.dumps(info)
    assert info["views"] == 3 and info["image_sizes"] == [[64, 48]]
    assert np.isclose(info["camera_distance_m"]["min"], 0.6) and np.isclose(info["camera_distance_m"]["max"], 0.6)
    assert np.isclose(info["focal_px"]["fx_min"], 70.0) and np.isclose(info["focal_px"]["fy_max"], 75.0)
    assert np.isclose(info["unit_sphere"]["radius_m"], 0.2)
    assert info["masks"] == {"hair": True, "bust": True, "person": False}
    (scene_dir / "gt").mkdir()
    (scene_dir / "gt" / "bust.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert describe_scene(load_scene(scene_dir))["gt"] == {"strands": False, "bust": True}
    (scene_dir / "gt" / "strands.npz").write_bytes(b"")
    assert load_scene(scene_dir).gt_strands == scene_dir / "gt" / "strands.npz"
    (scene_dir / "gt" / "strands.hair").write_bytes(b"")
    assert load_scene(scene_dir).gt_strands == scene_dir / "gt" / "strands.hair"


def _gap(d: Path) -> None:
    (d / "images" / "001.png").unlink()


def _image_without_camera(d: Path) -> None:
    shutil.copy(d / "images" / "002.png", d / "images" / "003.png")


def _rewrite_cams(d: Path, edit) -> None:
    with np.load(d / "cameras.npz") as z:
        data = {k: z[k].copy() for k in z.files}
    edit(data)
    with open(d / "cameras.npz", "wb") as f:
        np.savez(f, **data)


def _camera_without_image(d: Path) -> None:
    _rewrite_cams(d, lambda z: z.update(world_mat_3=z["world_mat_0"], scale_mat_3=z["scale_mat_0"]))


def _singular(d: Path) -> None:
    _rewrite_cams(d, lambda z: z["world_mat_1"].__setitem__((slice(0, 3), slice(0, 3)), 0.0))


def _non_finite(d: Path) -> None:
    _rewrite_cams(d, lambda z: z["world_mat_2"].__setitem__((0, 3), np.inf))


def _scale_mismatch(d: Path) -> None:
    _rewrite_cams(d, lambda z: z["scale_mat_1"].__setitem__((0, 0), 0.5))


def _mask_size(d: Path) -> None:
    write_mask(d / "masks" / "hair" / "001.png", np.ones((30, 40)))


def _missing_mask(d: Path) -> None:
    (d / "masks" / "bust" / "002.png").unlink()


def _extra_mask(d: Path) -> None:
    shutil.copy(d / "masks" / "hair" / "000.png", d / "masks" / "hair" / "005.png")


def _empty_mask(d: Path) -> None:
    write_mask(d / "masks" / "hair" / "001.png", np.zeros((H, W)))


def _corrupt_image(d: Path) -> None:
    (d / "images" / "000.png").write_bytes(b"\x89PNG not really")


def _bad_name(d: Path) -> None:
    write_image(d / "images" / "0004.png", np.zeros((H, W, 3), np.uint8))


def _bad_json(d: Path) -> None:
    (d / "scene.json").write_text('{"units": "m",\n "x": }')


def _bad_units(d: Path) -> None:
    (d / "scene.json").write_text('{"units": "mm"}')


@pytest.mark.parametrize(
    "mutate, words",
    [
        (_gap, ["images/001.png", "missing"]),
        (_image_without_camera, ["images/003.png", "no camera", "world_mat_3"]),
        (_camera_without_image, ["cameras.npz", "world_mat_3", "without image"]),
        (_singular, ["cameras.npz", "world_mat_1", "singular"]),
        (_non_finite, ["cameras.npz", "world_mat_2", "non-finite"]),
        (_scale_mismatch, ["cameras.npz", "scale_mat_1", "inconsistent"]),
        (_mask_size, ["masks/hair/001.png", "images/001.png", "40x30", "64x48"]),
        (_missing_mask, ["masks/bust/002.png", "missing"]),
        (_extra_mask, ["masks/hair/005.png", "extra"]),
        (_empty_mask, ["masks/hair/001.png", "empty"]),
        (_corrupt_image, ["images/000.png", "corrupt"]),
        (_bad_name, ["images/0004.png", "unexpected"]),
        (_bad_json, ["scene.json", "byte offset 21"]),
        (_bad_units, ["scene.json", "units"]),
    ],
)
def test_load_errors_name_the_file(scene_dir: Path, mutate, words) -> None:
    mutate(scene_dir)
    with pytest.raises(ValueError) as e:
        load_scene(scene_dir)
    msg = str(e.value)
    for w in words:
        assert w in msg, msg


def test_require_masks_and_optional_folders(scene_dir: Path) -> None:
    shutil.rmtree(scene_dir / "masks" / "bust")
    sc = load_scene(scene_dir)
    assert sc.bust_mask_paths is None and sc.hair_mask_paths is not None
    with pytest.raises(ValueError, match="masks/bust"):
        load_scene(scene_dir, require_masks=True)


def test_write_scene_validation(tmp_path: Path, scene_dir: Path) -> None:
    imgs, cams, hair, _ = make_views()
    with pytest.raises(ValueError, match="camera count mismatch"):
        write_scene(tmp_path / "a", images=imgs, cameras=cams[:2])
    with pytest.raises(ValueError, match="already holds a scene"):
        write_scene(scene_dir, images=imgs, cameras=cams)
    small = [Camera(c.K, c.R, c.t, 32, 48) for c in cams]
    with pytest.raises(ValueError, match="64x48 but its camera says 32x48"):
        write_scene(tmp_path / "b", images=imgs, cameras=small)
    with pytest.raises(ValueError, match="001.png: mask is empty"):
        write_scene(tmp_path / "c", images=imgs, cameras=cams, hair_masks=[hair[0], hair[1] * 0, hair[2]])
    # overwrite with two views removes the third view's files
    sc = write_scene(scene_dir, images=imgs[:2], cameras=cams[:2], overwrite=True)
    assert sc.num_views == 2 and sc.hair_mask_paths is None and not (scene_dir / "masks/hair/002.png").exists()


def test_validate_scene_in_memory(scene_dir: Path) -> None:
    sc = load_scene(scene_dir)
    validate_scene(sc)
    sc.cameras[1] = Camera(sc.cameras[1].K, sc.cameras[1].R * -1.0, sc.cameras[1].t, W, H)
    with pytest.raises(ValueError, match=r"001\.png.*rotation"):
        validate_scene(sc)
    sc = load_scene(scene_dir)
    sc.cameras.pop()
    with pytest.raises(ValueError, match="camera count mismatch"):
        validate_scene(sc)


def test_image_and_mask_channel_rules(tmp_path: Path) -> None:
    import cv2

    grey16 = (np.arange(12, dtype=np.uint16).reshape(3, 4) * 5000)
    cv2.imwrite(str(tmp_path / "g16.png"), grey16)
    np.testing.assert_allclose(read_mask(tmp_path / "g16.png"), grey16 / 65535.0, atol=1e-7)
    img = read_image(tmp_path / "g16.png")
    assert img.shape == (3, 4, 3) and img.dtype == np.uint8
    np.testing.assert_array_equal(img[..., 1], np.round(grey16 / 257.0).astype(np.uint8))
    rgb = np.zeros((3, 4, 3), np.uint8)
    rgb[..., 0] = 255  # red channel only
    write_image(tmp_path / "red.png", rgb)
    np.testing.assert_array_equal(read_image(tmp_path / "red.png"), rgb)  # RGB order kept
    assert read_mask(tmp_path / "red.png").min() == 1.0  # RGB mask: first (red) channel
    bgra = np.zeros((3, 4, 4), np.uint8)
    bgra[0, 0, 3] = 255  # alpha varies -> alpha is the mask
    cv2.imwrite(str(tmp_path / "a.png"), bgra)
    m = read_mask(tmp_path / "a.png")
    assert m[0, 0] == 1.0 and m.sum() == 1.0
    with pytest.raises(ValueError, match="nothere.png: mask file not found"):
        read_mask(tmp_path / "nothere.png")
    with pytest.raises(ValueError, match="in \\[0, 1\\]"):
        write_mask(tmp_path / "m.png", np.full((2, 2), 1.5))


def test_person_masks_folder(tmp_path: Path) -> None:
    imgs, cams, hair, bust = make_views()
    person = [np.maximum(h, b) for h, b in zip(hair, bust)]
    sc = write_scene(tmp_path / "p", images=imgs, cameras=cams, person_masks=person)
    assert [p.name for p in sc.meta["person_mask_paths"]] == ["000.png", "001.png", "002.png"]
    assert describe_scene(sc)["masks"] == {"hair": False, "bust": False, "person": True}
    write_mask(tmp_path / "p" / "masks" / "person" / "002.png", np.ones((H + 2, W)))
    with pytest.raises(ValueError, match=r"masks/person/002\.png.*64x50.*images/002\.png.*64x48"):
        load_scene(tmp_path / "p")


def test_empty_bust_mask_is_allowed(scene_dir: Path, caplog) -> None:
    """Long hair can hide the whole bust in a back view: an empty bust mask is kept, with a warning."""
    write_mask(scene_dir / "masks" / "bust" / "001.png", np.zeros((H, W)))
    with caplog.at_level("WARNING"):
        scene = load_scene(scene_dir)
    assert scene.num_views == 3 and "bust mask is empty" in caplog.text
