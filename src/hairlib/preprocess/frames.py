"""Frames of a monocular video: reading, sharpness, and selection of K sharp, evenly spread frames.

Input: a video file (``.mp4``, ``.mov``, anything OpenCV's FFMPEG backend decodes) or a folder of
frames (PNG / JPEG, taken in natural name order: ``frame2.png`` before ``frame10.png``).

Rotation metadata: phones store portrait videos as landscape streams with a rotation tag.
OpenCV (4.5+, and 5.x installed here) applies it when ``CAP_PROP_ORIENTATION_AUTO`` is on, which
is the FFMPEG backend's default; :func:`iter_video_frames` sets it explicitly and logs the tag
(``CAP_PROP_ORIENTATION_META``, degrees). Backends that ignore the tag (e.g. GStreamer) return the
stored orientation: pass ``rotate=90 | 180 | 270`` (clockwise) to turn the frames yourself.

Sharpness (paper supplement, "Monocular videos": frames "with no motion blur"): the variance of
the Laplacian of the grey frame downscaled to ``SHARPNESS_HEIGHT`` px, divided by the video's
median (1.0 = a typical frame of this video). A frame is *blurred* when its score is below
``min_sharpness`` times the median of its ``LOCAL_WINDOW`` neighbours in time (a relative
threshold: the content changes along an orbit, so a global threshold would drop whole sides of
the head), or in the lowest ``blur_quantile`` of the video.

Spread (:func:`select_frames`): ``"time"`` picks the sharp frames closest to K
instants evenly spaced in time; ``"angle"`` registers a subsample with COLMAP first and picks the
frames closest to K equally spaced azimuths about the orbit's up axis (what the paper means;
azimuths from :func:`hairlib.geometry.rigs.camera_azimuths`, interpolated in time for the
frames that were not in the subsample or did not register).

Outputs of :func:`select_frames`: ``out_dir/NNN.png`` (the selected frames in time order, 000..)
and ``out_dir/frames.csv`` with one row per source frame: frame, time_s, sharpness (score /
video median), local_ratio (score / local median), azimuth_deg (angle spread only), kept (0/1),
view (NNN of the written file, empty if dropped), reason.
"""

from __future__ import annotations

import csv
import logging
import re
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import cv2
import numpy as np

from hairlib.io.images import read_image, write_image

log = logging.getLogger("hairlib.preprocess")

VIDEO_EXTS = (".mp4", ".mov", ".m4v", ".avi", ".mkv")
FRAME_EXTS = (".png", ".jpg", ".jpeg")
SHARPNESS_HEIGHT = 360  # px; frames are scored at this height (or their own, if smaller)
LOCAL_WINDOW = 9  # frames in the running median of the relative blur threshold
FOLDER_FPS = 30.0  # time stamps of a folder of frames: index / fps
MIN_FRAMES = 8  # structure from motion needs at least this many registered frames
FRAMES_CSV = "frames.csv"
_VIEW_PNG = re.compile(r"^\d{3}\.png$")
_ROTATIONS = {0: None, 90: cv2.ROTATE_90_CLOCKWISE, 180: cv2.ROTATE_180, 270: cv2.ROTATE_90_COUNTERCLOCKWISE}


@dataclass
class VideoFrame:
    """One decoded frame: ``index`` in the source (0-based), ``time_s`` seconds, ``image`` (H, W, 3) uint8 RGB."""

    index: int
    time_s: float
    image: np.ndarray


def _natural_key(name: str) -> list:
    return [int(s) if s.isdigit() else s.lower() for s in re.split(r"(\d+)", name)]


def list_frame_files(folder: str | Path) -> list[Path]:
    """PNG / JPEG files of ``folder`` in natural name order (hidden files ignored)."""
    d = Path(folder)
    files = [p for p in d.iterdir() if p.is_file() and not p.name.startswith(".") and p.suffix.lower() in FRAME_EXTS]
    return sorted(files, key=lambda p: _natural_key(p.name))


def _resize(img: np.ndarray, max_height: int | None) -> np.ndarray:
    if max_height is None or img.shape[0] <= max_height:
        return img
    w = max(1, int(round(img.shape[1] * max_height / img.shape[0])))
    return cv2.resize(img, (w, int(max_height)), interpolation=cv2.INTER_AREA)


def _check_rotate(rotate: int | None, where: Path) -> int | None:
    if rotate is not None and rotate not in _ROTATIONS:
        raise ValueError(f"{where}: rotate must be None, 0, 90, 180 or 270 (clockwise degrees), got {rotate!r}")
    return rotate


def video_info(path: str | Path) -> dict:
    """{"kind": "video" | "folder", "fps", "num_frames" (container estimate for videos),
    "orientation_meta_deg", "orientation_auto"}; raises ValueError when unreadable."""
    p = Path(path)
    if p.is_dir():
        files = list_frame_files(p)
        return {"kind": "folder", "fps": FOLDER_FPS, "num_frames": len(files), "orientation_meta_deg": 0,
                "orientation_auto": False}
    cap = _open(p)
    try:
        return {"kind": "video", "fps": _fps(cap), "num_frames": int(cap.get(cv2.CAP_PROP_FRAME_COUNT)),
                "orientation_meta_deg": int(cap.get(cv2.CAP_PROP_ORIENTATION_META)),
                "orientation_auto": bool(cap.get(cv2.CAP_PROP_ORIENTATION_AUTO))}
    finally:
        cap.release()


def check_video_input(path: str | Path) -> dict:
    """Cheap check that ``path`` is a usable video input, for the workflow to run before any job:
    an existing video file that OpenCV opens and whose first frame decodes, or a folder holding
    at least one readable PNG / JPEG frame.

    Returns:
        :func:`video_info` of the input plus "first_frame_hw" (H, W) of its first frame.
    Raises:
        ValueError naming the file: missing, empty (0 bytes), unreadable or frame-less video, an
        unknown extension, a folder without frames, an unreadable first frame.
    """
    p = Path(path)
    if not p.exists():
        raise ValueError(f"{p}: no such video file or frame folder")
    if p.is_file() and p.suffix.lower() not in VIDEO_EXTS:
        raise ValueError(f"{p}: extension {p.suffix!r} is not a video ({', '.join(VIDEO_EXTS)}); "
                         f"give a video file or a folder of PNG/JPEG frames")
    info = video_info(p)
    first = next(iter_video_frames(p), None)  # raises ValueError naming the file when undecodable
    if first is None:
        raise ValueError(f"{p}: no decodable frame")
    info["first_frame_hw"] = tuple(int(v) for v in first.image.shape[:2])
    return info


def _open(p: Path) -> cv2.VideoCapture:
    if not p.is_file():
        raise ValueError(f"{p}: video file not found")
    if p.stat().st_size == 0:
        raise ValueError(f"{p}: empty video file (0 bytes)")
    cap = cv2.VideoCapture(str(p), cv2.CAP_FFMPEG)
    if not cap.isOpened():
        cap.release()
        raise ValueError(f"{p}: unreadable video (OpenCV's FFMPEG backend cannot open it; "
                         f"expected {', '.join(VIDEO_EXTS)} or a folder of PNG/JPEG frames)")
    cap.set(cv2.CAP_PROP_ORIENTATION_AUTO, 1.0)
    return cap


def _fps(cap: cv2.VideoCapture) -> float:
    fps = float(cap.get(cv2.CAP_PROP_FPS))
    return fps if np.isfinite(fps) and 0.5 < fps < 1000 else FOLDER_FPS


def iter_video_frames(path: str | Path, *, max_height: int | None = None, rotate: int | None = None,
                      indices: set[int] | None = None) -> Iterator[VideoFrame]:
    """Decode the frames of a video file or a folder of frames, in order.

    Args:
        path: video file or folder of PNG/JPEG frames.
        max_height: downscale (keeping the aspect ratio, INTER_AREA) frames taller than this.
        rotate: extra clockwise rotation in degrees (0/90/180/270), for backends that ignore
            the rotation tag (see the module docstring); None: none.
        indices: decode (and yield) only these frame indices; others are skipped cheaply.
    Yields:
        VideoFrame(index, time_s, (H, W, 3) uint8 RGB); time_s is the stream's time stamp of the
        frame (phones record at a variable frame rate), index / fps when the backend has none,
        index / FOLDER_FPS for a folder.
    Raises:
        ValueError naming the file: missing, empty or unreadable video, a folder without
        frames, an unreadable frame file.
    """
    p = Path(path)
    rot = _ROTATIONS[_check_rotate(rotate, p) or 0]
    if p.is_dir():
        files = list_frame_files(p)
        if not files:
            raise ValueError(f"{p}: no PNG/JPEG frames in this folder")
        for i, f in enumerate(files):
            if indices is not None and i not in indices:
                continue
            img = read_image(f)
            if rot is not None:
                img = cv2.rotate(img, rot)
            yield VideoFrame(i, i / FOLDER_FPS, _resize(img, max_height))
        return
    cap = _open(p)
    try:
        fps = _fps(cap)
        meta = int(cap.get(cv2.CAP_PROP_ORIENTATION_META))
        if meta:
            log.info("frames: %s carries a %d deg rotation tag; OpenCV auto-rotation is %s", p, meta,
                     "on" if cap.get(cv2.CAP_PROP_ORIENTATION_AUTO) else "OFF (pass rotate=...)")
        i = 0
        while True:
            if indices is not None and i not in indices:
                ok = cap.grab()
                if not ok:
                    break
                i += 1
                if i > max(indices, default=-1):
                    break
                continue
            ok, bgr = cap.read()
            if not ok or bgr is None:
                break
            img = np.ascontiguousarray(bgr[:, :, ::-1])
            if rot is not None:
                img = cv2.rotate(img, rot)
            ms = float(cap.get(cv2.CAP_PROP_POS_MSEC))  # the frame's own time stamp (variable frame rate)
            t = ms / 1000.0 if np.isfinite(ms) and (ms > 0 or i == 0) else i / fps
            yield VideoFrame(i, t, _resize(img, max_height))
            i += 1
        if i == 0:
            raise ValueError(f"{p}: the video holds no decodable frame (empty or corrupt stream)")
    finally:
        cap.release()


def read_video_frames(path: str | Path, *, max_height: int | None = None, rotate: int | None = None,
                      indices: list[int] | None = None) -> list[VideoFrame]:
    """All frames (or those in ``indices``) of a video file or frame folder as a list (see
    :func:`iter_video_frames`; a one-minute 1080p video does not fit in memory: use indices).

    Raises:
        ValueError naming the file (as :func:`iter_video_frames`), or when no frame was decoded.
    """
    want = None if indices is None else {int(i) for i in indices}
    frames = list(iter_video_frames(path, max_height=max_height, rotate=rotate, indices=want))
    if not frames:
        raise ValueError(f"{path}: no frames decoded" + ("" if want is None else f" at indices {sorted(want)[:5]}..."))
    if want is not None and len(frames) != len(want):
        missing = sorted(want - {f.index for f in frames})
        raise ValueError(f"{path}: frames {missing[:5]} not in the video ({len(frames)} of {len(want)} decoded)")
    return frames


def sharpness_score(image: np.ndarray) -> float:
    """Variance of the Laplacian of the grey image downscaled to SHARPNESS_HEIGHT px (float64).

    Args:
        image: (H, W, 3) uint8 RGB or (H, W) grey.
    """
    a = np.asarray(image)
    grey = cv2.cvtColor(a, cv2.COLOR_RGB2GRAY) if a.ndim == 3 else a
    grey = _resize(grey, SHARPNESS_HEIGHT).astype(np.float32) / 255.0
    return float(cv2.Laplacian(grey, cv2.CV_32F, ksize=3).var())


def blur_flags(scores: np.ndarray, *, min_sharpness: float, blur_quantile: float,
               window: int = LOCAL_WINDOW) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Relative blur test of a video's raw sharpness scores.

    Args:
        scores: (N,) raw scores (:func:`sharpness_score`), in time order.
        min_sharpness: a frame is blurred when score < min_sharpness * local median.
        blur_quantile: also drop frames whose score is in this lowest fraction of the video.
        window: frames in the centred running median (odd; clipped at the ends).
    Returns:
        normalised (N,) score / median of the video; local_ratio (N,) score / local median;
        blurred (N,) bool.
    """
    s = np.asarray(scores, dtype=np.float64)
    med = float(np.median(s)) if s.size else 1.0
    med = med if med > 0 else 1.0
    half = max(1, int(window) // 2)
    local = np.array([np.median(s[max(0, i - half): i + half + 1]) for i in range(len(s))]) if s.size else s
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(local > 0, s / np.where(local > 0, local, 1.0), 0.0)
    blurred = ratio < float(min_sharpness)
    if blur_quantile > 0 and s.size:
        blurred |= s < np.quantile(s, float(blur_quantile))
    return s / med, ratio, blurred


@dataclass
class FrameRecord:
    """The decision about one source frame (a row of frames.csv)."""

    index: int
    time_s: float
    sharpness: float
    local_ratio: float
    kept: bool
    reason: str
    view: str = ""
    azimuth_deg: float | None = None


@dataclass
class FrameSelection:
    """Result of :func:`select_frames`.

    Attributes:
        out_dir: folder of the written frames; paths: out_dir/NNN.png in time order;
        indices: source frame index of each written frame; times_s: their time stamps;
        records: one FrameRecord per source frame; spread: "time" or "angle" as used (with the
        reason when the angle spread fell back to time); source: the input; fps.
    """

    out_dir: Path
    paths: list[Path]
    indices: list[int]
    times_s: list[float]
    records: list[FrameRecord]
    spread: str
    source: Path
    fps: float
    info: dict = field(default_factory=dict)

    @property
    def csv_path(self) -> Path:
        return self.out_dir / FRAMES_CSV


def pick_nearest(values: np.ndarray, targets: np.ndarray, *, period: float | None = None) -> list[int]:
    """Greedy one-to-one choice: for each target (in order) the unused value closest to it.

    Args:
        values: (M,) candidate positions (time s, or azimuth deg); targets: (K,), K <= M.
        period: distances are taken modulo ``period`` (360 for a closed orbit), None: linear.
    Returns:
        K distinct candidate indices (positions into ``values``), sorted.
    """
    v = np.asarray(values, dtype=np.float64)
    used = np.zeros(len(v), bool)
    out = []
    for g in np.asarray(targets, dtype=np.float64):
        d = np.abs(v - g)
        if period is not None:
            d = np.minimum(d % period, period - d % period)
        d[used] = np.inf
        j = int(np.argmin(d))
        used[j] = True
        out.append(j)
    return sorted(out)


def pick_in_order(values: np.ndarray, targets: np.ndarray) -> list[int]:
    """Order-preserving choice: K increasing candidate indices whose values best fit the targets.

    Minimises sum_i (values[j_i] - targets[i])^2 over j_1 < ... < j_K by dynamic programming
    (O(K M) time and memory). Unlike the greedy :func:`pick_nearest`, a target whose nearest
    candidate was taken by its neighbour does not jump far away: the pick slides both.

    Args:
        values: (M,) candidate positions in time order (e.g. unwrapped azimuth, deg).
        targets: (K,) increasing target positions, K <= M.
    Returns:
        K candidate indices (positions into ``values``), increasing.
    """
    v = np.asarray(values, dtype=np.float64)
    t = np.asarray(targets, dtype=np.float64)
    m, k = len(v), len(t)
    if k > m:
        raise ValueError(f"pick_in_order: {k} targets for {m} candidates")
    back = np.zeros((k, m), dtype=np.int64)
    cost = (v - t[0]) ** 2
    for i in range(1, k):
        prev = np.full(m, np.inf)  # best cost of targets 0..i-1 ending strictly before j
        arg = np.zeros(m, dtype=np.int64)
        run = np.minimum.accumulate(cost)
        where = np.maximum.accumulate(np.where(cost <= run, np.arange(m), 0))  # running argmin
        prev[1:] = run[:-1]
        arg[1:] = where[:-1]
        back[i] = arg
        cost = (v - t[i]) ** 2 + prev
    j = int(np.argmin(cost))
    out = [j]
    for i in range(k - 1, 0, -1):
        j = int(back[i, j])
        out.append(j)
    return out[::-1]


def _angle_targets(az: np.ndarray, k: int) -> tuple[np.ndarray, float | None]:
    """K equally spaced azimuths over the covered range; a closed orbit wraps (period 360)."""
    lo, hi = float(az.min()), float(az.max())
    if hi - lo >= 360.0 * (1.0 - 1.0 / k):
        return az[0] + 360.0 * np.arange(k) / k, 360.0
    return np.linspace(lo, hi, k), None


def _probe_azimuths(source: Path, cand: np.ndarray, probe_frames: int, rotate, work: Path) -> np.ndarray:
    """Azimuth (deg, unwrapped in time) of every candidate frame from a COLMAP pass on a subsample."""
    from hairlib.preprocess.colmap import run_sfm
    from hairlib.geometry.rigs import camera_azimuths

    m = min(len(cand), int(probe_frames))
    probe = cand[np.unique(np.round(np.linspace(0, len(cand) - 1, m)).astype(int))]
    fdir = work / "probe_frames"
    fdir.mkdir(parents=True, exist_ok=True)
    for fr in iter_video_frames(source, max_height=400, rotate=rotate, indices=set(probe.tolist())):
        write_image(fdir / f"{fr.index:06d}.png", fr.image)
    sfm = run_sfm(fdir, work / "probe_sfm", matcher="sequential")
    reg = np.array([int(Path(n).stem) for n in sfm.names])
    az = np.degrees(np.unwrap(np.radians(camera_azimuths(sfm.cameras))))
    if az[-1] < az[0]:  # orbit clockwise about the up axis: count it forwards
        az = -az
    log.info("frames: angle probe registered %d of %d frames, azimuth span %.0f deg", len(reg), len(probe),
             az.max() - az.min())
    return np.interp(cand, reg, az)


def _write_csv(path: Path, records: list[FrameRecord]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frame", "time_s", "sharpness", "local_ratio", "azimuth_deg", "kept", "view", "reason"])
        for r in records:
            w.writerow([r.index, f"{r.time_s:.4f}", f"{r.sharpness:.4f}", f"{r.local_ratio:.4f}",
                        "" if r.azimuth_deg is None else f"{r.azimuth_deg:.2f}", int(r.kept), r.view, r.reason])


def select_frames(
    video: str | Path,
    out_dir: str | Path,
    num_frames: int = 60,
    *,
    max_height: int | None = None,
    blur_quantile: float = 0.0,
    min_sharpness: float = 0.5,
    spread: Literal["time", "angle"] = "time",
    probe_frames: int = 24,
    rotate: int | None = None,
    min_frames: int = MIN_FRAMES,
) -> FrameSelection:
    """Select ``num_frames`` sharp frames of a video spread evenly in time or viewing angle.

    Args:
        video: video file or folder of frames (see :func:`iter_video_frames`).
        out_dir: output folder: NNN.png frames and frames.csv (stale NNN.png are removed; on
            error nothing is written).
        num_frames: K, frames to select (the paper: 60); fewer are taken when fewer are sharp.
        max_height: downscale written frames taller than this (pixels), None: full size.
        blur_quantile: also drop this lowest fraction of sharpness scores (0: off).
        min_sharpness: blurred when score < min_sharpness * running median of LOCAL_WINDOW frames.
        spread: "time" or "angle" (a first COLMAP pass on ``probe_frames`` frames; falls back to
            "time", logged, when that pass fails).
        rotate: clockwise rotation for backends that ignore the rotation tag (see module doc).
        min_frames: fewer usable frames than this is an error.
    Returns:
        FrameSelection (records of every frame; the decision of each is also logged).
    Raises:
        ValueError naming the input: unreadable/empty video, bad arguments, or fewer than
        ``min_frames`` sharp frames (with the counts and what to try).
    """
    src, out = Path(video), Path(out_dir)
    if isinstance(num_frames, bool) or not isinstance(num_frames, (int, np.integer)) or not min_frames <= num_frames <= 999:
        raise ValueError(f"{src}: num_frames must be an integer in [{min_frames}, 999], got {num_frames!r}")
    if spread not in ("time", "angle"):
        raise ValueError(f"{src}: spread must be 'time' or 'angle', got {spread!r}")
    if not 0.0 <= blur_quantile < 1.0 or not 0.0 <= min_sharpness < 1.0:
        raise ValueError(f"{src}: need 0 <= blur_quantile < 1 and 0 <= min_sharpness < 1, got {blur_quantile}, {min_sharpness}")
    info = video_info(src)
    idx, times, raw = [], [], []
    for fr in iter_video_frames(src, rotate=rotate):
        idx.append(fr.index)
        times.append(fr.time_s)
        raw.append(sharpness_score(fr.image))
    idx_a, times_a = np.asarray(idx), np.asarray(times)
    norm, ratio, blurred = blur_flags(np.asarray(raw), min_sharpness=min_sharpness, blur_quantile=blur_quantile)
    flat = np.asarray(raw) < 1e-7  # a constant (e.g. black) frame
    blurred |= flat
    cand = np.flatnonzero(~blurred)
    if len(cand) < min_frames:
        raise ValueError(f"{src}: only {len(cand)} usable frames of {len(idx)} ({int(blurred.sum())} blurred or blank); "
                         f"structure from motion needs at least {min_frames}: try a longer or slower video, "
                         f"more light (less motion blur), or a lower min_sharpness (now {min_sharpness})")
    k = min(int(num_frames), len(cand))
    if k < num_frames:
        log.warning("frames: %s: only %d sharp frames for %d requested; taking all of them", src, k, num_frames)
    used_spread, az_all = "time", None
    if spread == "angle":
        try:
            with tempfile.TemporaryDirectory(prefix="hairlib_probe_") as tmp:
                az_all = _probe_azimuths(src, idx_a[cand], probe_frames, rotate, Path(tmp))
            targets, _ = _angle_targets(az_all, k)
            chosen = pick_in_order(az_all, targets)  # az_all is unwrapped in time
            used_spread = "angle"
        except ValueError as e:
            log.warning("frames: angle spread failed (%s); spreading evenly in time", e)
            used_spread, az_all = f"time (angle probe failed: {e})", None
    if az_all is None:
        chosen = pick_nearest(times_a[cand], np.linspace(times_a[cand[0]], times_a[cand[-1]], k))
    sel = cand[chosen]
    view_of = {int(j): f"{n:03d}" for n, j in enumerate(sel)}
    az_of = {} if az_all is None else {int(j): float(a) for j, a in zip(cand, az_all)}
    records = []
    for j in range(len(idx)):
        if flat[j]:
            reason = "dropped: blank frame (no texture)"
        elif blurred[j]:
            reason = (f"dropped: blurred (sharpness {ratio[j]:.2f} x local median < {min_sharpness})"
                      if ratio[j] < min_sharpness else f"dropped: blurred (lowest {blur_quantile:.0%} of the video)")
        elif j in view_of:
            reason = f"kept: sharp, selected as view {view_of[j]} ({used_spread.split(' ')[0]} spread)"
        else:
            reason = "dropped: sharp but not needed for an even spread"
        rec = FrameRecord(int(idx_a[j]), float(times_a[j]), float(norm[j]), float(ratio[j]), j in view_of, reason,
                          view_of.get(j, ""), az_of.get(j))
        records.append(rec)
        log.info("frames: frame %d (%.2f s) sharpness %.2f (%.2f x local): %s", rec.index, rec.time_s, rec.sharpness,
                 rec.local_ratio, reason)
    out.mkdir(parents=True, exist_ok=True)
    for p in out.iterdir():
        if _VIEW_PNG.match(p.name) and p.is_file():
            p.unlink()
    paths = []
    for fr in iter_video_frames(src, max_height=max_height, rotate=rotate, indices=set(idx_a[sel].tolist())):
        paths.append(out / f"{view_of[int(np.flatnonzero(idx_a == fr.index)[0])]}.png")
        write_image(paths[-1], fr.image)
    _write_csv(out / FRAMES_CSV, records)
    log.info("frames: %s -> %d frames in %s (%d blurred dropped, %s spread)", src, len(paths), out,
             int(blurred.sum()), used_spread)
    return FrameSelection(out, paths, [int(i) for i in idx_a[sel]], [float(t) for t in times_a[sel]], records,
                          used_spread, src, float(info["fps"]), info)


def read_frames_csv(path: str | Path) -> list[dict]:
    """Rows of a frames.csv written by :func:`select_frames` (dicts of strings)."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: frames.csv not found")
    with open(p, newline="") as f:
        rows = list(csv.DictReader(f))
    need = {"frame", "time_s", "sharpness", "kept", "view", "reason"}
    if not rows or not need <= set(rows[0]):
        raise ValueError(f"{p}: not a frames.csv (need columns {sorted(need)})")
    return rows
