"""Scene normalisation of a video reconstruction, and the video -> scene folder entry points.

``normalise_scene``: the NeuS ``scale_mat`` (X_world = scale_mat @ X_unit) of the sphere around the
head, from the sparse SfM points that project inside the person masks in most views: outliers
beyond median + 3 MAD-sigmas of the distance to the per-axis median rejected (twice), centre = the
centre of the robust bounding box (2nd..98th percentiles per axis: the points sample the visible
surface, denser on the face, so their median is pulled off the head centre), radius = ``radius_quantile`` of the remaining distances times ``margin``. Without masks the points
that project into the central part of most frames *and* lie inside the camera orbit (nearer the
point the cameras look at than 0.8 x the camera distance) are used: the subject of an orbit
video is in the middle of the frame, the background beyond the cameras.

Metric scale: SfM is defined up to a similarity, so the scene written by
:func:`build_video_scene` is in *SfM units*, not metres. ``scene.json`` stores
``"sfm_to_metres": null`` until the head-model fit (issue #3; the head model is in metres) finds the
factor s with X_metres = s * X_sfm; every output then returns to metres by that factor. Consumers
must check this key before quoting mm.

Entry points of the workflow (subject kind ``video``): :func:`select_frames_dir` (rule
``frames``) and :func:`build_video_scene` (rule ``colmap``; it accepts a video or the frames
folder that ``select_frames_dir`` wrote).
"""

from __future__ import annotations

import logging
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hairlib.io.cameras import normalisation_from_sphere
from hairlib.io.images import read_image, read_mask
from hairlib.io.scene_types import Camera, Scene

log = logging.getLogger("hairlib.preprocess")

MIN_POINTS = 20
CENTRAL_FRACTION = 0.5  # without masks: the central box (this fraction of width and height)
BOX_QUANTILE = 0.02  # robust bounding box of the subject points for the centre
INSIDE_ORBIT = 0.8  # without masks: points nearer the orbit target than this x the camera distance


def _inside(cam: Camera, X: np.ndarray, mask: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(visible, inside): in front and within the image; and on the mask (or the central box)."""
    uv, z = cam.project(X)
    h, w = int(cam.height), int(cam.width)
    u, v = np.round(uv[:, 0]), np.round(uv[:, 1])
    vis = (z > 0) & (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
    inside = np.zeros(len(X), bool)
    if mask is None:
        du, dv = 0.5 * CENTRAL_FRACTION * w, 0.5 * CENTRAL_FRACTION * h
        inside = vis & (np.abs(uv[:, 0] - (w - 1) / 2) <= du) & (np.abs(uv[:, 1] - (h - 1) / 2) <= dv)
    else:
        ui, vi = u[vis].astype(int), v[vis].astype(int)
        inside[vis] = mask[vi, ui] > 0.5
    return vis, inside


def normalise_scene(
    points3d: np.ndarray,
    cameras: Sequence[Camera],
    person_masks: Sequence[np.ndarray] | None = None,
    *,
    min_view_fraction: float = 0.6,
    radius_quantile: float = 0.95,
    margin: float = 1.5,
) -> np.ndarray:
    """NeuS scale_mat of the head sphere from sparse SfM points (module docstring for the method).

    Args:
        points3d: (P, 3) sparse points, world (SfM units).
        cameras: N OpenCV cameras of the same world.
        person_masks: N (H, W) masks in [0, 1] of the person (or head + hair), or None.
        min_view_fraction: a point is on the subject when it falls on the mask in at least this
            fraction of the views that see it (in front, inside the image).
        radius_quantile: quantile of the inlier distances to the centre taken as the radius.
        margin: the radius is multiplied by this. SIFT finds its points mostly on skin and
            clothing, few on hair, and hair reaches ~40% beyond the skull radius, hence 1.5
            (on the synthetic orbit video the sparse points give 0.10 m for a 0.19 m head sphere).
    Returns:
        (4, 4) float64 scale_mat, X_world = scale_mat @ X_unit.
    Raises:
        ValueError: bad shapes, mask / camera size mismatch, or fewer than MIN_POINTS points
        on the subject.
    """
    X = np.asarray(points3d, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != 3 or not np.all(np.isfinite(X)):
        raise ValueError(f"preprocess/normalise.py normalise_scene: points3d must be finite (P, 3), got {X.shape}")
    if not cameras:
        raise ValueError("preprocess/normalise.py normalise_scene: no cameras")
    if person_masks is not None and len(person_masks) != len(cameras):
        raise ValueError(f"preprocess/normalise.py normalise_scene: {len(person_masks)} masks for {len(cameras)} cameras")
    if not (0 < min_view_fraction <= 1 and 0 < radius_quantile <= 1 and margin > 0):
        raise ValueError("preprocess/normalise.py normalise_scene: need 0 < min_view_fraction <= 1, "
                         "0 < radius_quantile <= 1, margin > 0")
    seen = np.zeros(len(X))
    hits = np.zeros(len(X))
    for i, cam in enumerate(cameras):
        m = None
        if person_masks is not None:
            m = np.asarray(person_masks[i])
            if m.shape != (int(cam.height), int(cam.width)):
                raise ValueError(f"preprocess/normalise.py normalise_scene: mask {i} is {m.shape[::-1]} (W, H) "
                                 f"but camera {i} is {cam.width}x{cam.height}")
        vis, inside = _inside(cam, X, m)
        seen += vis
        hits += inside
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(seen > 0, hits / np.maximum(seen, 1), 0.0)
    keep = (frac >= min_view_fraction) & (seen >= min(3, len(cameras)))
    if person_masks is None:  # the subject lies inside the orbit, the background outside it
        target = orbit_target(cameras)
        dist = np.median([np.linalg.norm(c.center - target) for c in cameras])
        keep &= np.linalg.norm(X - target, axis=1) < INSIDE_ORBIT * dist
    on = X[keep]
    if len(on) < MIN_POINTS:
        raise ValueError(f"preprocess/normalise.py normalise_scene: only {len(on)} of {len(X)} sparse points lie on "
                         f"the subject in >= {min_view_fraction:.0%} of the views (need {MIN_POINTS}); "
                         f"check the person masks or add texture on the subject")
    c = np.median(on, axis=0)
    for _ in range(2):  # reject outliers beyond median + 3 MAD-sigmas of the distance to the median
        d = np.linalg.norm(on - c, axis=1)
        med = np.median(d)
        sigma = 1.4826 * np.median(np.abs(d - med))
        on = on[d <= med + 3.0 * max(sigma, 1e-12)]
        c = np.median(on, axis=0)
    # the points lie on the visible surface, denser on the textured side: centre the sphere on the
    # robust bounding box (2nd..98th percentiles) rather than on the median
    lo, hi = np.quantile(on, BOX_QUANTILE, axis=0), np.quantile(on, 1.0 - BOX_QUANTILE, axis=0)
    c = 0.5 * (lo + hi)
    d = np.linalg.norm(on - c, axis=1)
    radius = float(np.quantile(d, radius_quantile)) * float(margin)
    log.info("normalise: %d subject points, centre %s, radius %.4g (SfM units)", len(on), np.round(c, 4), radius)
    return normalisation_from_sphere(c, radius)


def orbit_target(cameras: Sequence[Camera]) -> np.ndarray:
    """(3,) least-squares point closest to all optical axes: what the cameras look at."""
    A = np.zeros((3, 3))
    b = np.zeros(3)
    for cam in cameras:
        d = np.asarray(cam.R)[2]
        P = np.eye(3) - np.outer(d, d)
        A += P
        b += P @ cam.center
    return np.linalg.lstsq(A, b, rcond=None)[0]


def camera_azimuths(cameras: Sequence[Camera]) -> np.ndarray:
    """(N,) azimuth in degrees of each camera centre about the orbit's up axis, in [-180, 180).

    Up axis: the normal of the plane through the camera centres when they lie near a plane
    (an orbit), sign-aligned with the cameras' mean up (-y of the OpenCV camera); else that mean
    up. Orbit centre: the least-squares point closest to all optical axes (what they look at).
    Azimuth 0 is the direction of the first camera.
    """
    C = np.stack([c.center for c in cameras])
    up_cam = -np.mean([np.asarray(c.R)[1] for c in cameras], axis=0)
    up_cam /= np.linalg.norm(up_cam) + 1e-300
    up = up_cam
    if len(C) >= 3:
        s, vt = np.linalg.svd(C - C.mean(0))[1:]
        if s[2] < 0.3 * s[1]:
            up = vt[2] * np.sign(vt[2] @ up_cam or 1.0)
    target = orbit_target(cameras)
    e1 = C[0] - target
    e1 -= (e1 @ up) * up
    e1 /= np.linalg.norm(e1) + 1e-300
    e2 = np.cross(up, e1)
    rel = C - target
    return np.degrees(np.arctan2(rel @ e2, rel @ e1))


def select_frames_dir(video: str | Path, out_dir: str | Path, num_frames: int = 60, **kwargs):
    """Rule ``frames``: :func:`hairlib.preprocess.frames.select_frames` into ``out_dir``."""
    from hairlib.preprocess.frames import select_frames

    return select_frames(video, out_dir, num_frames, **kwargs)


def build_video_scene(
    video: str | Path,
    out_scene_dir: str | Path,
    *,
    num_frames: int = 60,
    work_dir: str | Path | None = None,
    spread: str = "time",
    max_height: int | None = None,
    matcher: str = "sequential",
    camera_model: str = "SIMPLE_RADIAL",
    person_masks_dir: str | Path | None = None,
    num_threads: int = 2,
    overwrite: bool = False,
) -> Scene:
    """Video (or a frames folder from :func:`select_frames_dir`) -> frames -> SfM -> scene folder.

    Args:
        video: a video file / frame folder, or a folder holding frames.csv and NNN.png (then
            the selection is reused as is).
        out_scene_dir: the scene folder (``hairlib.io.scene`` layout). Nothing is written
            there unless SfM succeeds.
        work_dir: where frames/ and colmap/ go (a temporary folder when None).
        person_masks_dir: optional masks named like the frames (NNN.png) for the normalisation.
        other args: see :func:`select_frames` and :func:`hairlib.preprocess.colmap.run_sfm`.
    Returns:
        the Scene as loaded back (SfM units; meta["sfm_to_metres"] is None, see module doc).
    """
    from hairlib.io.scene import write_scene
    from hairlib.preprocess.colmap import run_sfm
    from hairlib.preprocess.frames import FRAMES_CSV, read_frames_csv, select_frames

    src = Path(video)
    with tempfile.TemporaryDirectory(prefix="hairlib_video_scene_") as tmp:
        work = Path(work_dir) if work_dir is not None else Path(tmp)
        if src.is_dir() and (src / FRAMES_CSV).is_file():
            frames_dir, rows = src, read_frames_csv(src / FRAMES_CSV)
            spread_used = "reused"
        else:
            sel = select_frames(src, work / "frames", num_frames, spread=spread, max_height=max_height)
            frames_dir, rows = sel.out_dir, read_frames_csv(sel.csv_path)
            spread_used = sel.spread
        sfm = run_sfm(frames_dir, work / "colmap", matcher=matcher, camera_model=camera_model,
                      num_threads=num_threads)
        masks = None
        if person_masks_dir is not None:
            masks = [read_mask(Path(person_masks_dir) / n) for n in sfm.names]
            # undistortion may crop: masks must match the undistorted size
            if any(m.shape != (c.height, c.width) for m, c in zip(masks, sfm.cameras)):
                import cv2

                masks = [cv2.resize(m, (c.width, c.height), interpolation=cv2.INTER_LINEAR)
                         for m, c in zip(masks, sfm.cameras)]
        scale_mat = normalise_scene(sfm.points3d, sfm.cameras, masks)
        images = [read_image(p) for p in sfm.image_paths]
        by_view = {r["view"]: r for r in rows if r["view"]}
        meta = {
            "source": "video", "video": str(src), "units": "m", "sfm_to_metres": None,
            "sfm_units_note": "cameras and scale_mat are in SfM units until sfm_to_metres is set (issue #3)",
            "frame_spread": spread_used,
            "views": [{"view": f"{i:03d}", "frame_file": n, "source_frame": int(by_view[Path(n).stem]["frame"])
                       if Path(n).stem in by_view else None} for i, n in enumerate(sfm.names)],
            "dropped_unregistered": sfm.dropped,
            "sharpness_log": {"frame": [int(r["frame"]) for r in rows], "sharpness": [float(r["sharpness"]) for r in rows],
                              "kept": [int(r["kept"]) for r in rows], "reason": [r["reason"] for r in rows]},
            "sfm": sfm.stats,
        }
        return write_scene(out_scene_dir, images=images, cameras=sfm.cameras, scale_mat=scale_mat, meta=meta,
                           overwrite=overwrite)
