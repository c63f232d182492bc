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
:func:`build_video_scene` is in *SfM units*, not metres: ``scene.json`` says
``"scene_units": "sfm"`` and ``"sfm_to_metres": null`` (unknown when the scene is written). The
factor comes from the head-model fit (rule ``head``; the head model is in metres): the fit's
isotropic scale s maps model metres to scene units, so sfm_to_metres = 1 / s. It is kept in
``results/{subject}/head/transform.json`` (key ``scene_to_metres``), never written back into the
scene folder (another rule's output); downstream stages read it with
:func:`hairlib.head.scene_to_metres` and convert with :func:`hairlib.head.points_to_metres` /
:func:`hairlib.head.strands_to_metres`. The scene's ``"units": "m"`` is only the scene-format
default (``hairlib.io.scene`` accepts no other value); ``scene_units`` is what counts.

Synthetic videos (``truth_dir``, a folder of :func:`hairlib.synth.video.render_orbit_video`):
the SfM cameras are aligned to the true ones by a Sim(3) (Umeyama on the camera centres,
X_true = s R X_sfm + t, so the true sfm_to_metres is s), the rendered hair / person masks of
the registered frames become the scene's ``masks/``, and the ground truth (``gt/head.npz``,
``gt/bust.obj``) is mapped into the SfM frame, so the ``synthetic`` landmark backend projects it
through the SfM cameras; ``scene.json["ground_truth"]`` records the alignment and its errors.

Entry point of the workflow (subject kind ``video``): :func:`build_video_scene` (rule ``colmap``;
it accepts a video or the frames folder that :func:`hairlib.preprocess.frames.select_frames`
wrote in rule ``frames``).
"""

from __future__ import annotations

import logging
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hairlib.geometry.rigs import orbit_target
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
    truth_dir: str | Path | None = None,
    num_threads: int = 2,
    overwrite: bool = False,
) -> Scene:
    """Video (or a frames folder from :func:`hairlib.preprocess.frames.select_frames`) -> frames -> SfM -> scene folder.

    Args:
        video: a video file / frame folder, or a folder holding frames.csv and NNN.png (then
            the selection is reused as is).
        out_scene_dir: the scene folder (``hairlib.io.scene`` layout). Nothing is written
            there unless SfM succeeds.
        work_dir: where frames/ and colmap/ go (a temporary folder when None).
        person_masks_dir: optional masks named like the frames (NNN.png) for the normalisation.
        truth_dir: optional synthetic orbit-video folder (``hairlib.synth.video``): its masks
            and ground truth are carried into the scene (module docstring); needs the frames'
            source indices (frames.csv), i.e. frames selected from that video.
        other args: see :func:`select_frames` and :func:`hairlib.preprocess.colmap.run_sfm`.
    Returns:
        the Scene as loaded back (SfM units: meta["scene_units"] == "sfm" and
        meta["sfm_to_metres"] is None, see module doc).
    Raises:
        ValueError naming the folder: as :func:`run_sfm`; a ``truth_dir`` that is not an orbit
        video, or whose frame count does not match the selected frames.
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
        by_view = {r["view"]: r for r in rows if r["view"]}
        source_frames = [int(by_view[Path(n).stem]["frame"]) if Path(n).stem in by_view else None for n in sfm.names]
        masks = hair_masks = truth = None
        if truth_dir is not None:
            truth = _load_truth(truth_dir, source_frames)
            masks = _resized([read_mask(truth["person_masks"][f]) for f in source_frames], sfm.cameras)
            if truth["hair_masks"] is not None:
                hair_masks = _resized([read_mask(truth["hair_masks"][f]) for f in source_frames], sfm.cameras)
        elif person_masks_dir is not None:
            masks = [read_mask(Path(person_masks_dir) / n) for n in sfm.names]
            # undistortion may crop: masks must match the undistorted size
            if any(m.shape != (c.height, c.width) for m, c in zip(masks, sfm.cameras)):
                import cv2

                masks = [cv2.resize(m, (c.width, c.height), interpolation=cv2.INTER_LINEAR)
                         for m, c in zip(masks, sfm.cameras)]
        scale_mat = normalise_scene(sfm.points3d, sfm.cameras, masks)
        images = [read_image(p) for p in sfm.image_paths]
        meta = {
            "source": "video", "video": str(src), "units": "m", "scene_units": "sfm", "sfm_to_metres": None,
            "sfm_units_note": ("cameras and scale_mat are in SfM units; the factor to metres is "
                               "results/{subject}/head/transform.json 'scene_to_metres' (hairlib.head.scene_to_metres)"),
            "frame_spread": spread_used,
            "views": [{"view": f"{i:03d}", "frame_file": n, "source_frame": f}
                      for i, (n, f) in enumerate(zip(sfm.names, source_frames))],
            "dropped_unregistered": sfm.dropped,
            "sharpness_log": {"frame": [int(r["frame"]) for r in rows], "sharpness": [float(r["sharpness"]) for r in rows],
                              "kept": [int(r["kept"]) for r in rows], "reason": [r["reason"] for r in rows]},
            "sfm": sfm.stats,
        }
        if truth is not None:
            meta["ground_truth"] = align_to_truth(sfm.cameras, [truth["cameras"][f] for f in source_frames])
            meta["ground_truth"]["truth_dir"] = str(truth_dir)
        scene = write_scene(out_scene_dir, images=images, cameras=sfm.cameras, scale_mat=scale_mat, meta=meta,
                            overwrite=overwrite, hair_masks=hair_masks, person_masks=masks if truth is not None else None)
        if truth is not None:
            _write_sfm_ground_truth(Path(out_scene_dir) / "gt", truth, meta["ground_truth"])
        return scene


def _resized(masks: list[np.ndarray], cameras: Sequence[Camera]) -> list[np.ndarray]:
    """Masks resized to their camera's size (frames may be downscaled, undistortion may crop)."""
    import cv2

    return [m if m.shape == (c.height, c.width) else
            cv2.resize(m, (c.width, c.height), interpolation=cv2.INTER_LINEAR) for m, c in zip(masks, cameras)]


def _load_truth(truth_dir: str | Path, source_frames: list[int | None]) -> dict:
    """Cameras, masks and ground-truth files of an orbit-video folder, checked against the frames."""
    from hairlib.preprocess.frames import list_frame_files
    from hairlib.synth.video import GT_DIR, HAIR_MASKS_DIR, MASKS_DIR, load_orbit_video

    root = Path(truth_dir)
    video = load_orbit_video(root)
    n = len(video.cameras)
    if any(f is None or not 0 <= f < n for f in source_frames):
        raise ValueError(f"{root}: the selected frames' source indices {source_frames[:8]}... do not fit this "
                         f"{n}-frame orbit video (frames.csv must come from this video)")
    person = list_frame_files(root / MASKS_DIR)
    hair = list_frame_files(root / HAIR_MASKS_DIR) if (root / HAIR_MASKS_DIR).is_dir() else None
    if len(person) != n or (hair is not None and len(hair) != n):
        raise ValueError(f"{root}: {len(person)} person masks / {len(hair or [])} hair masks for {n} frames")
    for name in ("head.npz", "bust.obj"):
        if not (root / GT_DIR / name).is_file():
            raise ValueError(f"{root / GT_DIR / name}: missing (render the orbit video again with this hairlib)")
    return {"cameras": video.cameras, "person_masks": person, "hair_masks": hair, "gt": root / GT_DIR}


def align_to_truth(cameras: Sequence[Camera], true_cameras: Sequence[Camera]) -> dict:
    """Sim(3) X_true = s R X_sfm + t from the camera centres (Umeyama,
    :func:`hairlib.geometry.similarity.align_cameras`), and the residual errors.

    Args:
        cameras: N SfM cameras; true_cameras: the N true cameras of the same frames (metres).
    Returns:
        JSON-ready dict: sfm_to_metres (= s), R (3x3), t (3,) metres, median / max camera-centre
        error (metres, after alignment), median rotation error (degrees), num_cameras.
    """
    from hairlib.geometry.similarity import align_cameras

    if len(cameras) != len(true_cameras) or len(cameras) < 3:
        raise ValueError(f"preprocess/normalise.py align_to_truth: need >= 3 camera pairs, got {len(cameras)} "
                         f"and {len(true_cameras)}")
    sim, err = align_cameras(cameras, true_cameras)
    return {"sfm_to_metres": float(sim.s), "R": sim.R.tolist(), "t": sim.t.tolist(),
            "centre_error_median_m": err["centre_error_median"], "centre_error_max_m": err["centre_error_max"],
            "rotation_error_median_deg": err["rotation_error_median_deg"], "num_cameras": len(cameras),
            "transform": "X_true = sfm_to_metres * R @ X_sfm + t (true world frame, metres)"}


def _write_sfm_ground_truth(gt_out: Path, truth: dict, sim3: dict) -> None:
    """gt/head.npz and gt/bust.obj of the synthetic video, mapped into the SfM frame (X_sfm =
    R^T (X_true - t) / s); gt/strands.hair and gt/metres/ keep the metric originals."""
    import shutil

    from hairlib.io.meshes import read_mesh, write_mesh

    from hairlib.geometry.similarity import Sim3

    sfm_to_true = Sim3(float(sim3["sfm_to_metres"]), np.asarray(sim3["R"], np.float64), np.asarray(sim3["t"], np.float64))
    true_to_sfm = sfm_to_true.inverse()

    def to_sfm(X: np.ndarray) -> np.ndarray:
        return true_to_sfm.apply(np.asarray(X, np.float64))

    gt_in = Path(truth["gt"])
    gt_out.mkdir(parents=True, exist_ok=True)
    with np.load(gt_in / "head.npz") as z:
        np.savez(gt_out / "head.npz", vertices=to_sfm(z["vertices"]), landmarks3d=to_sfm(z["landmarks3d"]),
                 betas=z["betas"], units="sfm")
    mesh = read_mesh(gt_in / "bust.obj")
    write_mesh(gt_out / "bust.obj", to_sfm(mesh.vertices), np.asarray(mesh.faces))
    metric = gt_out / "metres"
    metric.mkdir(exist_ok=True)
    for p in gt_in.iterdir():
        if p.is_file():
            shutil.copy2(p, metric / p.name)
