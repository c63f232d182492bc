"""The H3DS dataset layout (CrisalixSA/h3ds), read as is and converted to metres.

Layout of one subject (all lengths in MILLIMETRES on disk)::

    <subject>/image/img_NNNN.jpg   RGB views, NNNN = 0000, 0001, ... without gaps
    <subject>/mask/mask_NNNN.png   full-head (person) mask per view; H3DS has no hair mask
    <subject>/cameras.npz          world_mat_i = K [R | t_mm] (4x4), scale_mat_i (unit -> mm)
    <subject>/full_head.obj        head scan, mm
    <subject>/landmarks.txt        one "name vertex_index" per line (index into full_head.obj)
    <subject>/regions/<name>.txt   one vertex index of full_head.obj per line (face, nose, ...)

In memory (:func:`load_h3ds`) everything is metres: camera t / 1000, scale_mat rows scaled,
landmark positions = full_head vertices[index] / 1000.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from hairlib.io.cameras import check_camera, compose_projection, normalisation_from_sphere, read_cameras_npz, view_indices
from hairlib.io.images import image_size, write_image, write_mask
from hairlib.io.meshes import read_mesh, write_mesh
from hairlib.io.scene import _validate
from hairlib.io.scene_types import Camera, Scene

MM_PER_M = 1000.0
_IMG = re.compile(r"^img_(\d{4})\.jpg$")
_MASK = re.compile(r"^mask_(\d{4})\.png$")
_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")
SPHERE_MARGIN = 1.1  # unit-sphere radius / head-mesh radius when cameras.npz has no scale_mat


def camera_mm_to_m(cam: Camera) -> Camera:
    """Same camera with the world in metres instead of mm (t / 1000; K, R unchanged)."""
    t = np.asarray(cam.t, np.float64) / MM_PER_M
    return Camera(K=cam.K.copy(), R=cam.R.copy(), t=t, width=cam.width, height=cam.height)


def scale_mat_mm_to_m(S_mm: np.ndarray) -> np.ndarray:
    """(4, 4) X_mm = S_mm X_unit  ->  X_m = S_m X_unit with S_m = diag(1e-3, 1e-3, 1e-3, 1) S_mm."""
    return np.diag([1 / MM_PER_M] * 3 + [1.0]) @ np.asarray(S_mm, np.float64)


def _files(folder: Path, pat: re.Pattern, what: str) -> list[Path]:
    if not folder.is_dir():
        raise ValueError(f"{folder}: missing {what} folder")
    found: dict[int, Path] = {}
    for p in sorted(folder.iterdir()):
        if p.name.startswith("."):
            continue
        m = pat.match(p.name)
        if m is None or not p.is_file():
            raise ValueError(f"{p}: unexpected entry in the {what} folder (expected {pat.pattern})")
        found[int(m.group(1))] = p
    if not found:
        raise ValueError(f"{folder}: no {what} files")
    return [found.get(i) for i in range(max(found) + 1)]  # None marks a gap


def _read_landmarks(path: Path, num_vertices: int) -> tuple[list[str], np.ndarray]:
    names, ids = [], []
    for k, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        tok = line.split()
        if len(tok) != 2 or not re.fullmatch(r"-?\d+", tok[1]):
            raise ValueError(f"{path}: line {k}: expected 'name vertex_index', got {line!r}")
        idx = int(tok[1])
        if not 0 <= idx < num_vertices:
            raise ValueError(f"{path}: line {k}: vertex index {idx} out of range [0, {num_vertices}) of full_head.obj")
        if tok[0] in names:
            raise ValueError(f"{path}: line {k}: duplicate landmark {tok[0]!r}")
        names.append(tok[0])
        ids.append(idx)
    return names, np.asarray(ids, dtype=np.int64)


def _read_region(path: Path, num_vertices: int) -> np.ndarray:
    ids = []
    for k, line in enumerate(path.read_text().splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        if not re.fullmatch(r"-?\d+", s):
            raise ValueError(f"{path}: line {k}: expected one integer vertex index, got {line!r}")
        if not 0 <= int(s) < num_vertices:
            raise ValueError(f"{path}: line {k}: vertex index {s} out of range [0, {num_vertices}) of full_head.obj")
        ids.append(int(s))
    return np.asarray(ids, dtype=np.int64)


def load_h3ds(folder: str | Path) -> Scene:
    """Read one H3DS subject as a Scene in metres.

    Returns:
        Scene with names "0000".., OpenCV cameras in metres, image paths, no hair/bust
        masks, scale_mat in metres (from scale_mat_i, or when absent the bounding sphere of
        full_head.obj enlarged by SPHERE_MARGIN), and meta:
        ``units``="m", ``source``="h3ds", ``person_mask_paths`` (full-head masks), ``h3ds``:
        {head_mesh (path of full_head.obj), mesh_units "mm", landmark_names, landmark_vertex_ids (M,) int64,
        landmarks (M, 3) float64 metres, regions {name: (k,) int64 vertex ids},
        scale_mat_from}.
    Raises:
        ValueError naming the file: missing/extra views or gaps, missing masks or cameras,
        size mismatches, empty masks, bad camera matrices, malformed landmark/region files.
    """
    root = Path(folder)
    if not root.is_dir():
        raise ValueError(f"{root}: H3DS subject folder not found")
    imgs = _files(root / "image", _IMG, "image")
    for i, p in enumerate(imgs):
        if p is None:
            raise ValueError(f"{root / 'image' / f'img_{i:04d}.jpg'}: missing image "
                             "(views are numbered from 0000 without gaps)")
    n = len(imgs)
    masks = _files(root / "mask", _MASK, "mask")
    for i in range(n, len(masks)):
        if masks[i] is not None:
            raise ValueError(f"{masks[i]}: extra mask with no image image/img_{i:04d}.jpg")
    for i in range(n):
        if i >= len(masks) or masks[i] is None:
            raise ValueError(f"{root / 'mask' / f'mask_{i:04d}.png'}: missing mask for image {imgs[i].name}")
    masks = masks[:n]

    cam_path = root / "cameras.npz"
    if not cam_path.is_file():
        raise ValueError(f"{cam_path}: missing camera file")
    try:
        with np.load(cam_path, allow_pickle=False) as z:
            keys = list(z.files)
    except Exception as e:  # noqa: BLE001
        raise ValueError(f"{cam_path}: not a readable .npz file ({e})") from e
    cam_idx = view_indices(keys)
    for i in range(n):
        if i not in cam_idx:
            raise ValueError(f"{imgs[i]}: image has no camera ({cam_path} lacks key world_mat_{i})")
    for j in cam_idx:
        if j >= n:
            raise ValueError(f"{cam_path}: key world_mat_{j} is a camera without image (image/img_{j:04d}.jpg missing)")
    sizes = [image_size(p) for p in imgs]
    cams_mm, S_mm = read_cameras_npz(cam_path, n, sizes)
    cameras = [camera_mm_to_m(c) for c in cams_mm]

    mesh_path = root / "full_head.obj"
    mesh = read_mesh(mesh_path)
    verts_m = np.asarray(mesh.vertices, dtype=np.float64) / MM_PER_M
    if view_indices(keys, "scale_mat"):
        scale_mat, scale_from = scale_mat_mm_to_m(S_mm), "cameras.npz"
    else:
        c = 0.5 * (verts_m.min(0) + verts_m.max(0))
        scale_mat = normalisation_from_sphere(c, SPHERE_MARGIN * float(np.linalg.norm(verts_m - c, axis=1).max()))
        scale_from = "full_head.obj bounding sphere"

    lm_path = root / "landmarks.txt"
    names, ids = _read_landmarks(lm_path, len(verts_m)) if lm_path.is_file() else ([], np.zeros(0, np.int64))
    regions: dict[str, np.ndarray] = {}
    if (root / "regions").is_dir():
        for p in sorted((root / "regions").glob("*.txt")):
            regions[p.stem] = _read_region(p, len(verts_m))
    scene = Scene(
        names=[f"{i:04d}" for i in range(n)],
        cameras=cameras,
        image_paths=list(imgs),
        scale_mat=scale_mat,
        root=root,
        meta={
            "units": "m",
            "source": "h3ds",
            "person_mask_paths": list(masks),
            "h3ds": {
                "head_mesh": mesh_path,
                "mesh_units": "mm",
                "landmark_names": names,
                "landmark_vertex_ids": ids,
                "landmarks": verts_m[ids],
                "regions": regions,
                "scale_mat_from": scale_from,
            },
        },
    )
    _validate(scene, sizes)
    return scene


def write_h3ds(
    folder: str | Path,
    scene_images: Sequence[np.ndarray],
    cameras: Sequence[Camera],
    head_mesh_vertices: np.ndarray,
    head_faces: np.ndarray,
    landmarks: Mapping[str, int],
    regions: Mapping[str, np.ndarray],
    masks: Sequence[np.ndarray],
    *,
    scale_mat: np.ndarray | None = None,
    jpeg_quality: int = 95,
) -> Scene:
    """Export a subject in the H3DS layout (millimetres) and return it read back by load_h3ds.

    Args:
        scene_images: N (H, W, 3) uint8 RGB images (written as JPEG, ``jpeg_quality``).
        cameras: N OpenCV cameras in metres (size must match the images).
        head_mesh_vertices: (V, 3) metres; head_faces: (F, 3) int.
        landmarks: name -> vertex index of the head mesh (names without whitespace).
        regions: name -> vertex indices (file regions/<name>.txt).
        masks: N (H, W) full-head masks in [0, 1].
        scale_mat: (4, 4) unit -> metres; None: head-mesh bounding sphere x SPHERE_MARGIN.

    Existing files of the layout are overwritten; img_/mask_ files of views >= N are removed
    so the folder stays consistent. Other files in ``folder`` are left alone.
    """
    root = Path(folder)
    n = len(scene_images)
    if n == 0 or len(cameras) != n or len(masks) != n:
        raise ValueError(f"{root}: need as many cameras and masks as images, got {n} images, "
                         f"{len(cameras)} cameras, {len(masks)} masks")
    v_m = np.asarray(head_mesh_vertices, dtype=np.float64)
    if v_m.ndim != 2 or v_m.shape[1] != 3 or len(v_m) == 0:
        raise ValueError(f"{root / 'full_head.obj'}: vertices must be (V, 3), got {v_m.shape}")
    for name, idx in landmarks.items():
        if not _NAME.match(name) or not 0 <= int(idx) < len(v_m):
            raise ValueError(f"{root / 'landmarks.txt'}: bad landmark {name!r} -> {idx} ({len(v_m)} vertices)")
    for name, ids in regions.items():
        ids = np.asarray(ids)
        if not _NAME.match(name) or (ids.size and (ids.min() < 0 or ids.max() >= len(v_m))):
            raise ValueError(f"{root / 'regions' / (name + '.txt')}: bad region name or vertex index out of range")
    if scale_mat is None:
        c = 0.5 * (v_m.min(0) + v_m.max(0))
        scale_mat = normalisation_from_sphere(c, SPHERE_MARGIN * float(np.linalg.norm(v_m - c, axis=1).max()))
    S_mm = np.diag([MM_PER_M] * 3 + [1.0]) @ np.asarray(scale_mat, np.float64)
    for i, (img, cam, m) in enumerate(zip(scene_images, cameras, masks)):
        img = np.asarray(img)
        check_camera(cam, f"{root}: camera of view {i:04d}")
        if img.ndim != 3 or (img.shape[1], img.shape[0]) != (int(cam.width), int(cam.height)):
            raise ValueError(f"{root}: view {i:04d}: image {img.shape} does not match camera {cam.width}x{cam.height}")
        if np.asarray(m).shape != img.shape[:2]:
            raise ValueError(f"{root / 'mask' / f'mask_{i:04d}.png'}: mask {np.asarray(m).shape} "
                             f"vs image {img.shape[:2]} (H, W)")
    for sub, pat in (("image", _IMG), ("mask", _MASK)):  # stale views beyond n would break the layout
        if (root / sub).is_dir():
            for p in (root / sub).iterdir():
                if (m := pat.match(p.name)) and int(m.group(1)) >= n:
                    p.unlink()
    for i, (img, m) in enumerate(zip(scene_images, masks)):
        write_image(root / "image" / f"img_{i:04d}.jpg", np.asarray(img), jpeg_quality=jpeg_quality)
        write_mask(root / "mask" / f"mask_{i:04d}.png", m)
    npz = {}
    for i, cam in enumerate(cameras):
        npz[f"world_mat_{i}"] = compose_projection(cam.K, cam.R, np.asarray(cam.t, np.float64) * MM_PER_M)
        npz[f"scale_mat_{i}"] = S_mm
    with open(root / "cameras.npz", "wb") as f:
        np.savez(f, **npz)
    write_mesh(root / "full_head.obj", v_m * MM_PER_M, head_faces)
    (root / "landmarks.txt").write_text("".join(f"{k} {int(v)}\n" for k, v in landmarks.items()))
    (root / "regions").mkdir(exist_ok=True)
    for name, ids in regions.items():
        (root / "regions" / f"{name}.txt").write_text("".join(f"{int(j)}\n" for j in np.asarray(ids).reshape(-1)))
    return load_h3ds(root)
