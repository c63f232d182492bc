"""The scene folder: images, masks, NeuS cameras, optional ground truth (docs/formats.md).

Layout (metres, OpenCV cameras after loading)::

    <scene>/images/NNN.png        RGB, one per view, NNN = 000, 001, ... without gaps
    <scene>/masks/hair/NNN.png    optional folder; if present exactly one mask per view
    <scene>/masks/bust/NNN.png    optional folder; if present exactly one mask per view
    <scene>/masks/person/NNN.png  optional full silhouette (e.g. imported H3DS masks), same rule
    <scene>/cameras.npz           NeuS/IDR world_mat_i (+ scale_mat_i), metres
    <scene>/gt/strands.hair       optional ground-truth strands (or one gt/strands.<ext>)
    <scene>/gt/bust.obj           optional ground-truth bust mesh, metres
    <scene>/scene.json            optional free-form metadata ({"units": "m", ...})
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from pathlib import Path

import logging

import numpy as np

from hairlib.io.cameras import check_camera, check_scale_mat, read_cameras_npz, view_indices, write_cameras_npz
from hairlib.io.images import image_size, read_mask, write_image, write_mask
from hairlib.io.scene_types import Camera, Scene

IMAGES_DIR = "images"
HAIR_MASKS_DIR = "masks/hair"
BUST_MASKS_DIR = "masks/bust"
PERSON_MASKS_DIR = "masks/person"
CAMERAS_FILE = "cameras.npz"
GT_STRANDS_FILE = "gt/strands.hair"
GT_BUST_FILE = "gt/bust.obj"
META_FILE = "scene.json"
_VIEW_FILE = re.compile(r"^(\d{3})\.png$")


log = logging.getLogger(__name__)


def view_name(i: int) -> str:
    """View name of index i: three digits, e.g. 7 -> "007"."""
    return f"{int(i):03d}"


def _list_views(folder: Path, what: str) -> dict[int, Path]:
    """Index -> file for every NNN.png in ``folder`` (hidden files ignored)."""
    out: dict[int, Path] = {}
    for p in sorted(folder.iterdir()):
        if p.name.startswith("."):
            continue
        m = _VIEW_FILE.match(p.name)
        if m is None or not p.is_file():
            raise ValueError(f"{p}: unexpected entry in the {what} folder (expected NNN.png, 3 digits from 000)")
        out[int(m.group(1))] = p
    return out


def _mask_paths(root: Path, sub: str, n: int) -> list[Path] | None:
    folder = root / sub
    if not folder.exists():
        return None
    if not folder.is_dir():
        raise ValueError(f"{folder}: expected a folder of masks")
    found = _list_views(folder, sub)
    for i in range(n):
        if i not in found:
            raise ValueError(f"{folder / (view_name(i) + '.png')}: missing mask for view {view_name(i)} "
                             f"({IMAGES_DIR}/{view_name(i)}.png exists; a mask folder needs one mask per view)")
    for i in sorted(found):
        if i >= n:
            raise ValueError(f"{found[i]}: extra mask with no image {IMAGES_DIR}/{view_name(i)}.png ({n} views)")
    return [found[i] for i in range(n)]


def _read_meta(path: Path) -> dict:
    if not path.exists():
        return {}
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
        meta = json.loads(text)
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not UTF-8 text (byte offset {e.start})") from e
    except json.JSONDecodeError as e:
        off = len(text[: e.pos].encode("utf-8"))
        raise ValueError(f"{path}: invalid JSON at byte offset {off} (line {e.lineno}): {e.msg}") from e
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: must hold a JSON object, got {type(meta).__name__}")
    if meta.get("units", "m") != "m":
        raise ValueError(f"{path}: key 'units' must be \"m\" (metres), got {meta['units']!r}")
    return meta


def _gt_strands(root: Path) -> Path | None:
    """gt/strands.hair, else the single other gt/strands.<ext> file, else None."""
    if (root / GT_STRANDS_FILE).is_file():
        return root / GT_STRANDS_FILE
    others = sorted(p for p in (root / "gt").glob("strands.*") if p.is_file()) if (root / "gt").is_dir() else []
    if len(others) > 1:
        raise ValueError(f"{root / 'gt'}: several ground-truth strand files {[p.name for p in others]}; keep one")
    return others[0] if others else None


def load_scene(folder: str | Path, *, require_masks: bool = False) -> Scene:
    """Read and validate a scene folder; cameras are converted once to OpenCV K, R, t.

    Args:
        folder: the scene folder (layout in the module docstring).
        require_masks: when True both masks/hair and masks/bust must be present.
    Returns:
        Scene with names "000".., cameras (metres), file paths, scale_mat, gt paths, meta
        (scene.json contents, plus ``person_mask_paths`` when masks/person exists).
    Raises:
        ValueError naming the offending file: missing/extra views or gaps, missing cameras,
        image vs mask size mismatch, unreadable images, empty masks, singular or non-finite
        camera matrices, inconsistent scale_mats, invalid scene.json.
    """
    root = Path(folder)
    if not root.is_dir():
        raise ValueError(f"{root}: scene folder not found")
    img_dir = root / IMAGES_DIR
    if not img_dir.is_dir():
        raise ValueError(f"{img_dir}: missing images folder")
    found = _list_views(img_dir, IMAGES_DIR)
    if not found:
        raise ValueError(f"{img_dir}: no images (expected 000.png, 001.png, ...)")
    n = max(found) + 1
    for i in range(n):
        if i not in found:
            raise ValueError(f"{img_dir / (view_name(i) + '.png')}: missing image: views are numbered from 000 "
                             f"without gaps but {img_dir} holds {len(found)} images up to {view_name(n - 1)}.png")
    image_paths = [found[i] for i in range(n)]

    cam_path = root / CAMERAS_FILE
    if not cam_path.is_file():
        raise ValueError(f"{cam_path}: missing camera file")
    try:
        with np.load(cam_path, allow_pickle=False) as z:
            cam_idx = view_indices(z.files)
    except Exception as e:  # noqa: BLE001
        raise ValueError(f"{cam_path}: not a readable .npz file ({e})") from e
    for i in range(n):
        if i not in cam_idx:
            raise ValueError(f"{image_paths[i]}: image has no camera ({cam_path} lacks key world_mat_{i})")
    for j in cam_idx:
        if j >= n:
            raise ValueError(f"{cam_path}: key world_mat_{j} is a camera without image "
                             f"({IMAGES_DIR}/{view_name(j)}.png missing; {n} images)")
    sizes = [image_size(p) for p in image_paths]
    cameras, scale_mat = read_cameras_npz(cam_path, n, sizes)

    hair = _mask_paths(root, HAIR_MASKS_DIR, n)
    bust = _mask_paths(root, BUST_MASKS_DIR, n)
    person = _mask_paths(root, PERSON_MASKS_DIR, n)
    if require_masks:
        for sub, paths in ((HAIR_MASKS_DIR, hair), (BUST_MASKS_DIR, bust)):
            if paths is None:
                raise ValueError(f"{root / sub}: masks required but the folder is missing")
    scene = Scene(
        names=[view_name(i) for i in range(n)],
        cameras=cameras,
        image_paths=image_paths,
        hair_mask_paths=hair,
        bust_mask_paths=bust,
        scale_mat=scale_mat,
        gt_strands=_gt_strands(root),
        gt_bust=(root / GT_BUST_FILE) if (root / GT_BUST_FILE).is_file() else None,
        root=root,
        meta=_read_meta(root / META_FILE),
    )
    if person is not None:
        scene.meta["person_mask_paths"] = person
    _validate(scene, sizes)
    return scene


def validate_scene(scene: Scene) -> None:
    """Check an in-memory Scene against its files; raises ValueError naming the file.

    Checks: equal counts of names / cameras / images / masks, valid cameras and scale_mat,
    readable images whose size matches their camera, readable non-empty masks of the image
    size (hair, bust and ``meta["person_mask_paths"]`` when present).
    """
    _validate(scene, None)


def _validate(scene: Scene, sizes: list[tuple[int, int]] | None) -> None:
    n = len(scene.names)
    where = scene.root if scene.root is not None else "scene"
    if n == 0:
        raise ValueError(f"{where}: scene has no views")
    if len(scene.cameras) != n or len(scene.image_paths) != n:
        raise ValueError(f"{where}: camera count mismatch: {n} names, {len(scene.cameras)} cameras, "
                         f"{len(scene.image_paths)} images")
    if len(set(scene.names)) != n:
        raise ValueError(f"{where}: view names are not unique")
    check_scale_mat(scene.scale_mat, f"{where}: scale_mat")
    if sizes is None:
        sizes = [image_size(p) for p in scene.image_paths]
    for i, (cam, p, (w, h)) in enumerate(zip(scene.cameras, scene.image_paths, sizes)):
        check_camera(cam, f"{p}: camera of view {scene.names[i]}")
        if (int(cam.width), int(cam.height)) != (w, h):
            raise ValueError(f"{p}: image is {w}x{h} but its camera says {cam.width}x{cam.height}")
    groups = [("hair mask", scene.hair_mask_paths), ("bust mask", scene.bust_mask_paths),
              ("person mask", scene.meta.get("person_mask_paths"))]
    for what, paths in groups:
        if paths is None:
            continue
        if len(paths) != n:
            raise ValueError(f"{where}: {len(paths)} {what}s for {n} views")
        for p, img, (w, h) in zip(paths, scene.image_paths, sizes):
            m = read_mask(p)
            if m.shape != (h, w):
                raise ValueError(f"{p}: {what} is {m.shape[1]}x{m.shape[0]} but image {img} is {w}x{h}")
            if not np.any(m > 0):
                if what == "bust mask":  # legitimate: long hair can hide the whole bust in a back view
                    log.warning("%s: bust mask is empty (the bust is hidden in this view)", p)
                    continue
                raise ValueError(f"{p}: {what} is empty (all zero)")


def _clear_views(folder: Path) -> None:
    """Remove the NNN.png files of a folder, and the folder itself when that empties it."""
    if folder.is_dir():
        for p in folder.iterdir():
            if _VIEW_FILE.match(p.name) and p.is_file():
                p.unlink()
        if not any(folder.iterdir()):
            folder.rmdir()


def write_scene(
    folder: str | Path,
    *,
    images: Sequence[np.ndarray],
    cameras: Sequence[Camera],
    hair_masks: Sequence[np.ndarray] | None = None,
    bust_masks: Sequence[np.ndarray] | None = None,
    scale_mat: np.ndarray | None = None,
    meta: dict | None = None,
    overwrite: bool = False,
    person_masks: Sequence[np.ndarray] | None = None,
) -> Scene:
    """Write a scene folder and return it as loaded back by :func:`load_scene`.

    Args:
        images: N (H_i, W_i, 3) uint8 RGB arrays; W_i x H_i must equal camera i's size.
        cameras: N OpenCV cameras, metres.
        hair_masks, bust_masks, person_masks: optional N (H_i, W_i) float arrays in [0, 1],
            none all zero (person: full silhouette, written to masks/person).
        scale_mat: (4, 4) X_world = scale_mat @ X_unit; identity when None.
        meta: JSON-serialisable dict for scene.json ("units": "m" is added).
        overwrite: replace an existing scene's views (only NNN.png, cameras.npz, scene.json).
    """
    root = Path(folder)
    n = len(images)
    if n == 0:
        raise ValueError(f"{root}: no images to write")
    if len(cameras) != n:
        raise ValueError(f"{root}: camera count mismatch: {len(cameras)} cameras for {n} images")
    for i, (img, cam) in enumerate(zip(images, cameras)):
        a = np.asarray(img)
        if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3:
            raise ValueError(f"{root}: image {view_name(i)} must be (H, W, 3) uint8, got {a.shape} {a.dtype}")
        check_camera(cam, f"{root}: camera {view_name(i)}")
        if (a.shape[1], a.shape[0]) != (int(cam.width), int(cam.height)):
            raise ValueError(f"{root}: image {view_name(i)} is {a.shape[1]}x{a.shape[0]} but its camera says "
                             f"{cam.width}x{cam.height}")
    mask_sets = ((HAIR_MASKS_DIR, hair_masks), (BUST_MASKS_DIR, bust_masks), (PERSON_MASKS_DIR, person_masks))
    for sub, masks in mask_sets:
        if masks is None:
            continue
        if len(masks) != n:
            raise ValueError(f"{root / sub}: {len(masks)} masks for {n} images")
        for i, (m, img) in enumerate(zip(masks, images)):
            m = np.asarray(m)
            if m.shape != np.asarray(img).shape[:2]:
                raise ValueError(f"{root / sub / (view_name(i) + '.png')}: mask is {m.shape} but image is "
                                 f"{np.asarray(img).shape[:2]} (H, W)")
            if not np.any(m > 0) and sub != BUST_MASKS_DIR:  # an empty bust mask is legitimate (hidden bust)
                raise ValueError(f"{root / sub / (view_name(i) + '.png')}: mask is empty (all zero)")
    meta = dict(meta or {})
    meta.pop("person_mask_paths", None)  # re-derived from masks/person on load
    if meta.setdefault("units", "m") != "m":
        raise ValueError(f"{root / META_FILE}: key 'units' must be \"m\", got {meta['units']!r}")
    try:
        meta_text = json.dumps(meta, indent=2, sort_keys=True)
    except TypeError as e:
        raise ValueError(f"{root / META_FILE}: meta is not JSON-serialisable ({e})") from e

    existing = (root / CAMERAS_FILE).exists() or ((root / IMAGES_DIR).is_dir() and any((root / IMAGES_DIR).iterdir()))
    if existing and not overwrite:
        raise ValueError(f"{root}: already holds a scene (pass overwrite=True to replace it)")
    for sub in (IMAGES_DIR, HAIR_MASKS_DIR, BUST_MASKS_DIR, PERSON_MASKS_DIR):
        _clear_views(root / sub)
    for i, img in enumerate(images):
        write_image(root / IMAGES_DIR / f"{view_name(i)}.png", np.asarray(img))
    for sub, masks in mask_sets:
        for i, m in enumerate(masks or []):
            write_mask(root / sub / f"{view_name(i)}.png", m)
    write_cameras_npz(root / CAMERAS_FILE, list(cameras), scale_mat)
    (root / META_FILE).write_text(meta_text + "\n")
    return load_scene(root)


def describe_scene(scene: Scene) -> dict:
    """JSON-serialisable summary for ``hairlib info``.

    Keys: root, views, image_sizes (unique [width, height]), focal_px (min/max of fx, fy),
    camera_distance_m (min/mean/max of |camera centre| to the world origin), unit_sphere
    (centre and radius from scale_mat, metres), masks (hair/bust/person present), gt
    (strands/bust present), meta_keys, and for H3DS scenes h3ds (landmark count, region names).
    """
    fx = np.array([c.K[0, 0] for c in scene.cameras], dtype=np.float64)
    fy = np.array([c.K[1, 1] for c in scene.cameras], dtype=np.float64)
    dist = np.array([np.linalg.norm(c.center) for c in scene.cameras], dtype=np.float64)
    S = np.asarray(scene.scale_mat, dtype=np.float64)
    out = {
        "root": None if scene.root is None else str(scene.root),
        "views": scene.num_views,
        "image_sizes": [list(s) for s in sorted({(int(c.width), int(c.height)) for c in scene.cameras})],
        "focal_px": {"fx_min": float(fx.min()), "fx_max": float(fx.max()),
                     "fy_min": float(fy.min()), "fy_max": float(fy.max())},
        "camera_distance_m": {"min": float(dist.min()), "mean": float(dist.mean()), "max": float(dist.max())},
        "unit_sphere": {"center_m": [float(v) for v in S[:3, 3]],
                        "radius_m": float(abs(np.linalg.det(S[:3, :3])) ** (1.0 / 3.0))},
        "masks": {"hair": scene.hair_mask_paths is not None, "bust": scene.bust_mask_paths is not None,
                  "person": scene.meta.get("person_mask_paths") is not None},
        "gt": {"strands": scene.gt_strands is not None, "bust": scene.gt_bust is not None},
        "meta_keys": sorted(str(k) for k in scene.meta),
    }
    h3 = scene.meta.get("h3ds")
    if isinstance(h3, dict):
        out["h3ds"] = {"landmarks": len(h3.get("landmark_names", [])), "regions": sorted(h3.get("regions", {})),
                       "scale_mat_from": h3.get("scale_mat_from")}
    return out
