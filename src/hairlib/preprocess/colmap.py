"""Structure from motion of selected video frames with COLMAP through pycolmap 4.x, on the CPU.

Pipeline (``run_sfm``): SIFT extraction into ``work_dir/database.db`` (one shared camera by
default), matching, incremental mapping, the largest model kept and written to
``work_dir/sparse/`` (COLMAP binary: cameras.bin, images.bin, points3D.bin), undistortion to
PINHOLE through ``pycolmap.undistort_images`` into ``work_dir/undistorted/`` when the camera model
has distortion, and conversion to OpenCV cameras.

Matchers: ``"exhaustive"`` matches every pair (quadratic; fine up to ~100 frames);
``"sequential"`` matches each frame with its ``overlap`` successors *circularly*, i.e. the last
frames are also matched with the first ones: this is the loop closure of an orbit video around a
subject (COLMAP's own loop detection needs a vocabulary-tree file, which is not shipped and
cannot be downloaded here). The pairs go through ``pycolmap.match_image_pairs``.

Conventions: COLMAP's ``Image.cam_from_world()`` is x_cam = R X + t with x right, y down,
z forward, the OpenCV convention of :class:`hairlib.io.scene_types.Camera`; but COLMAP puts the
centre of the top-left pixel at (0.5, 0.5) while ``Camera`` puts it at (0, 0), so the principal
point is shifted by -0.5 px. SfM units are arbitrary (no metric scale): see
:mod:`hairlib.preprocess.normalise`.

pycolmap signals weak texture not by an exception but by an *empty* result (no model, or a
model with a handful of images): both are turned into a ValueError that says what to try.
"""

from __future__ import annotations

import logging
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from hairlib.io.images import image_size
from hairlib.io.scene_types import Camera

log = logging.getLogger("hairlib.preprocess")

IMAGE_EXTS = (".png", ".jpg", ".jpeg")
MIN_REGISTERED = 8
MIN_REGISTERED_FRACTION = 0.5
ADVICE = ("try: more texture in the scene (clothing, a patterned background), less motion blur "
          "(slower camera, more light), more overlap between frames (more frames, slower orbit), or "
          "matcher='exhaustive'")


@dataclass
class SfMResult:
    """A sparse reconstruction converted to OpenCV cameras (SfM units, not metres).

    Attributes:
        work_dir: the working folder (database.db, sparse/, undistorted/).
        names: file names (in ``frames_dir``) of the registered frames, in input order.
        cameras: one OpenCV PINHOLE Camera per registered frame (undistorted), SfM units.
        image_paths: the undistorted image of each registered frame (the input frame itself
            when the camera model has no distortion).
        points3d: (P, 3) float64 sparse points, SfM world frame.
        point_errors: (P,) mean reprojection error of each point, pixels.
        dropped: file names of input frames that did not register.
        stats: JSON-serialisable summary (counts, reprojection error, timings, options).
    """

    work_dir: Path
    names: list[str]
    cameras: list[Camera]
    image_paths: list[Path]
    points3d: np.ndarray
    point_errors: np.ndarray
    dropped: list[str] = field(default_factory=list)
    stats: dict = field(default_factory=dict)


def list_frames(frames_dir: str | Path) -> list[str]:
    """Sorted file names of the PNG / JPEG images in ``frames_dir`` (hidden files ignored)."""
    d = Path(frames_dir)
    if not d.is_dir():
        raise ValueError(f"{d}: frames folder not found")
    names = sorted(p.name for p in d.iterdir() if p.is_file() and not p.name.startswith(".")
                   and p.suffix.lower() in IMAGE_EXTS)
    if not names:
        raise ValueError(f"{d}: no PNG/JPEG frames in this folder")
    return names


def sequential_pairs(names: list[str], overlap: int, *, loop: bool = True) -> list[tuple[str, str]]:
    """Pairs (i, i + k) for k = 1..overlap; with ``loop`` the indices wrap around (loop closure)."""
    n = len(names)
    pairs = set()
    for i in range(n):
        for k in range(1, overlap + 1):
            j = i + k
            if j >= n:
                if not loop:
                    break
                j -= n
            if j != i:
                pairs.add((min(i, j), max(i, j)))
    return [(names[i], names[j]) for i, j in sorted(pairs)]


def _pycolmap():
    try:
        import pycolmap
    except ImportError as e:  # pragma: no cover - pycolmap is a declared dependency
        raise ValueError("preprocess/colmap.py: pycolmap is not installed (pip install pycolmap)") from e
    return pycolmap


def camera_to_opencv(cam, rigid, where: str) -> Camera:
    """pycolmap Camera (PINHOLE / SIMPLE_PINHOLE) + Rigid3d cam_from_world -> OpenCV Camera.

    The principal point moves by -0.5 px (COLMAP: top-left pixel centre at (0.5, 0.5)).
    """
    model = str(cam.model_name)
    p = np.asarray(cam.params, dtype=np.float64)
    if model == "PINHOLE":
        fx, fy, cx, cy = p
    elif model == "SIMPLE_PINHOLE":
        fx, cx, cy = p
        fy = fx
    else:
        raise ValueError(f"{where}: camera model {model} has distortion; undistort first")
    K = np.array([[fx, 0.0, cx - 0.5], [0.0, fy, cy - 0.5], [0.0, 0.0, 1.0]])
    R = np.asarray(rigid.rotation.matrix(), dtype=np.float64)
    t = np.asarray(rigid.translation, dtype=np.float64).reshape(3)
    return Camera(K=K, R=R, t=t, width=int(cam.width), height=int(cam.height))


def run_sfm(
    frames_dir: str | Path,
    work_dir: str | Path,
    *,
    matcher: Literal["exhaustive", "sequential"] = "exhaustive",
    camera_model: Literal["SIMPLE_RADIAL", "PINHOLE"] = "SIMPLE_RADIAL",
    single_camera: bool = True,
    num_threads: int = 2,
    overlap: int = 8,
    max_num_features: int = 8192,
    seed: int = 0,
) -> SfMResult:
    """COLMAP SfM of the frames in ``frames_dir`` (all on the CPU).

    Args:
        frames_dir: folder of PNG/JPEG frames (one video: same size for all with single_camera).
        work_dir: working folder; database.db, sparse/ and undistorted/ are replaced.
        matcher: "exhaustive" (all pairs) or "sequential" (circular window of ``overlap``).
        camera_model: "SIMPLE_RADIAL" (f, cx, cy, k; undistorted to PINHOLE afterwards) or
            "PINHOLE" (fx, fy, cx, cy; no undistortion).
        single_camera: one shared camera for every frame (a single phone video).
        num_threads: CPU threads for extraction, matching and mapping.
        overlap: neighbours per frame of the sequential matcher.
        max_num_features: SIFT features per image.
        seed: random seed of the mapper (deterministic RANSAC sampling).
    Returns:
        SfMResult of the largest model (SfM units).
    Raises:
        ValueError: no frames, frames of different sizes with single_camera, an empty
        reconstruction, fewer than 8 registered frames, or under half the input registered;
        the message says how many registered and what to try.
    """
    pycolmap = _pycolmap()
    frames_dir = Path(frames_dir)
    work = Path(work_dir)
    if matcher not in ("exhaustive", "sequential"):
        raise ValueError(f"preprocess/colmap.py run_sfm: matcher must be 'exhaustive' or 'sequential', got {matcher!r}")
    if camera_model not in ("SIMPLE_RADIAL", "PINHOLE"):
        raise ValueError(f"preprocess/colmap.py run_sfm: camera_model must be 'SIMPLE_RADIAL' or 'PINHOLE', "
                         f"got {camera_model!r}")
    names = list_frames(frames_dir)
    if len(names) < 2:
        raise ValueError(f"{frames_dir}: {len(names)} frame(s); structure from motion needs at least "
                         f"{MIN_REGISTERED}")
    if single_camera:
        sizes = {n: image_size(frames_dir / n) for n in names}
        if len(set(sizes.values())) > 1:
            first = sizes[names[0]]
            odd = next(n for n in names if sizes[n] != first)
            raise ValueError(f"{frames_dir / odd}: frame is {sizes[odd][0]}x{sizes[odd][1]} but {names[0]} is "
                             f"{first[0]}x{first[1]}; one shared camera needs equal sizes (or single_camera=False)")
    if matcher == "exhaustive" and len(names) > 150:
        log.warning("sfm: exhaustive matching of %d frames is quadratic (%d pairs); consider matcher='sequential'",
                    len(names), len(names) * (len(names) - 1) // 2)
    work.mkdir(parents=True, exist_ok=True)
    db = work / "database.db"
    for p in (db, work / "database.db-shm", work / "database.db-wal"):
        p.unlink(missing_ok=True)
    for sub in ("models", "sparse", "undistorted"):
        shutil.rmtree(work / sub, ignore_errors=True)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()

    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = camera_model
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.num_threads = int(num_threads)
    extraction.use_gpu = False
    extraction.sift.max_num_features = int(max_num_features)
    pycolmap.extract_features(db, frames_dir, image_names=names,
                              camera_mode=pycolmap.CameraMode.SINGLE if single_camera else pycolmap.CameraMode.PER_IMAGE,
                              reader_options=reader, extraction_options=extraction, device=pycolmap.Device.cpu)
    timings["extract_s"] = time.perf_counter() - t0
    with pycolmap.Database.open(str(db)) as database:
        keypoints = {im.name: int(database.num_keypoints_for_image(im.image_id)) for im in database.read_all_images()}
    kp = np.array([keypoints.get(n, 0) for n in names])
    log.info("sfm: %d frames, SIFT keypoints per frame: median %d, min %d (%s)", len(names), int(np.median(kp)),
             int(kp.min()), names[int(np.argmin(kp))])

    t1 = time.perf_counter()
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = int(num_threads)
    matching.use_gpu = False
    if matcher == "exhaustive":
        pycolmap.match_exhaustive(db, matching_options=matching, device=pycolmap.Device.cpu)
    else:
        pair_file = work / "pairs.txt"
        pairs = sequential_pairs(names, int(overlap), loop=True)
        pair_file.write_text("".join(f"{a} {b}\n" for a, b in pairs))
        pairing = pycolmap.ImportedPairingOptions()
        pairing.match_list_path = str(pair_file)
        pycolmap.match_image_pairs(db, matching_options=matching, pairing_options=pairing, device=pycolmap.Device.cpu)
    timings["match_s"] = time.perf_counter() - t1

    t2 = time.perf_counter()
    options = pycolmap.IncrementalPipelineOptions()
    options.num_threads = int(num_threads)
    options.random_seed = int(seed)
    options.min_model_size = 3
    models_dir = work / "models"
    models_dir.mkdir()
    models = pycolmap.incremental_mapping(db, frames_dir, models_dir, options=options)
    timings["map_s"] = time.perf_counter() - t2
    hint = (f"SIFT found a median of {int(np.median(kp))} keypoints per frame"
            + (" (weak texture)" if np.median(kp) < 1000 else ""))
    if not models:
        raise ValueError(f"{frames_dir}: structure from motion found no reconstruction: 0 of {len(names)} frames "
                         f"registered; {hint}; {ADVICE}")
    best_id = max(models, key=lambda k: models[k].num_reg_images())
    rec = models[best_id]
    n_reg = int(rec.num_reg_images())
    if n_reg < MIN_REGISTERED or n_reg < MIN_REGISTERED_FRACTION * len(names):
        raise ValueError(f"{frames_dir}: only {n_reg} of {len(names)} frames registered in the largest model "
                         f"(need at least {MIN_REGISTERED} and at least half; {len(models)} model(s)); {hint}; {ADVICE}")
    sparse = work / "sparse"
    sparse.mkdir()
    rec.write(sparse)

    t3 = time.perf_counter()
    cam0 = next(iter(rec.cameras.values()))
    if str(cam0.model_name) in ("PINHOLE", "SIMPLE_PINHOLE"):
        out_rec, image_dir = rec, frames_dir
    else:
        und = work / "undistorted"
        pycolmap.undistort_images(und, sparse, frames_dir, output_type="COLMAP", num_threads=int(num_threads))
        out_rec, image_dir = pycolmap.Reconstruction(und / "sparse"), und / "images"
    timings["undistort_s"] = time.perf_counter() - t3

    by_name = {im.name: im for im in out_rec.images.values() if im.has_pose}
    reg_names = [n for n in names if n in by_name]
    dropped = [n for n in names if n not in by_name]
    for n in dropped:
        log.info("sfm: frame %s did not register: dropped", n)
    cams = [camera_to_opencv(by_name[n].camera, by_name[n].cam_from_world(), f"{work / 'sparse'}: image {n}")
            for n in reg_names]
    pts = out_rec.points3D
    points3d = np.array([p.xyz for p in pts.values()], dtype=np.float64).reshape(-1, 3)
    errors = np.array([p.error for p in pts.values()], dtype=np.float64)
    timings["total_s"] = time.perf_counter() - t0
    stats = {
        "num_frames": len(names), "num_registered": len(reg_names), "num_models": len(models),
        "num_points3d": int(len(points3d)), "mean_reprojection_error_px": float(rec.compute_mean_reprojection_error()),
        "mean_track_length": float(rec.compute_mean_track_length()),
        "keypoints_median": int(np.median(kp)), "keypoints_min": int(kp.min()),
        "matcher": matcher, "camera_model": camera_model, "camera_params": [float(v) for v in cam0.params],
        "single_camera": bool(single_camera), "num_threads": int(num_threads),
        "pycolmap_version": str(getattr(pycolmap, "__version__", "?")),
        **{k: round(v, 3) for k, v in timings.items()},
    }
    log.info("sfm: %d/%d frames registered, %d points, reprojection %.2f px, %.1f s", len(reg_names), len(names),
             len(points3d), stats["mean_reprojection_error_px"], timings["total_s"])
    return SfMResult(work, reg_names, cams, [image_dir / n for n in reg_names], points3d, errors, dropped, stats)
