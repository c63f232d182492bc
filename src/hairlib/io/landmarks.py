"""The landmark container of hairlib: 68-point iBUG landmarks of V views with per-point confidence,
its files (``landmarks.npz`` + ``NNN.json`` per view) and a preview drawing.

Pixel convention: the scene cameras' (OpenCV, pixel centres at integer coordinates, (0, 0)
the centre of the top-left pixel). iBUG order: 0-16 jaw from the subject's right (image left
in a frontal photo), 17-21 / 22-26 right / left brow, 27-35 nose, 36-41 / 42-47 right / left
eye, 48-59 outer and 60-67 inner lips. The detectors that produce them are in
:mod:`hairlib.preprocess.landmarks`; the head fit (:mod:`hairlib.head.fit`) reads them from here.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

NUM_LANDMARKS = 68
NPZ_FILE = "landmarks.npz"
#: iBUG contours drawn by :func:`landmarks_preview` as (first, last, closed).
CONTOURS = ((0, 16, False), (17, 21, False), (22, 26, False), (27, 30, False), (31, 35, False),
            (36, 41, True), (42, 47, True), (48, 59, True), (60, 67, True))


@dataclass
class Landmarks:
    """2D landmarks of V views.

    Attributes:
        points: (V, 68, 2) float64 pixels (u right, v down); NaN for views without a face.
        confidence: (V, 68) float64 in [0, 1]; 0 = not visible / not detected.
        has_face: (V,) bool; False = no face found in the view (all confidences 0).
        names: V view names ("000", ...).
        backend: which backend produced them.
    """

    points: np.ndarray
    confidence: np.ndarray
    has_face: np.ndarray
    names: list[str] = field(default_factory=list)
    backend: str = "unknown"

    def __post_init__(self) -> None:
        # copies: the face-less views are blanked below, which must not write into the caller's arrays
        self.points = np.array(self.points, dtype=np.float64)
        self.confidence = np.array(self.confidence, dtype=np.float64)
        self.has_face = np.array(self.has_face, dtype=bool).reshape(-1)
        n = len(self.has_face)
        if not self.names:
            self.names = [f"{i:03d}" for i in range(n)]
        self.names = [str(s) for s in self.names]
        if self.points.shape != (n, NUM_LANDMARKS, 2) or self.confidence.shape != (n, NUM_LANDMARKS) or len(self.names) != n:
            raise ValueError(f"io/landmarks.py Landmarks: expected points ({n}, 68, 2), confidence ({n}, 68) "
                             f"and {n} names, got {self.points.shape}, {self.confidence.shape}, {len(self.names)}")
        if not np.all(np.isfinite(self.confidence)) or self.confidence.min(initial=0) < 0 or self.confidence.max(initial=0) > 1:
            raise ValueError("io/landmarks.py Landmarks: confidence must be finite and in [0, 1]")
        for i in np.flatnonzero(self.has_face):
            if not np.all(np.isfinite(self.points[i][self.confidence[i] > 0])):
                raise ValueError(f"io/landmarks.py Landmarks: view {self.names[i]}: non-finite points "
                                 f"with confidence > 0")
        self.confidence[~self.has_face] = 0.0
        self.points[~self.has_face] = np.nan

    @property
    def num_views(self) -> int:
        return len(self.has_face)

    def view_dict(self, i: int) -> dict:
        """JSON-friendly record of view i (``points`` / ``confidence`` None without a face)."""
        face = bool(self.has_face[i])
        return {"view": self.names[i], "backend": self.backend, "has_face": face,
                "points": self.points[i].round(4).tolist() if face else None,
                "confidence": self.confidence[i].round(4).tolist() if face else None}


def save_landmarks(out_dir: str | Path, lmk: Landmarks) -> Path:
    """Write ``landmarks.npz`` (points, confidence, has_face, names, backend) and ``NNN.json`` per view."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out / NPZ_FILE, points=lmk.points, confidence=lmk.confidence, has_face=lmk.has_face,
                        names=np.array(lmk.names), backend=np.array(lmk.backend))
    for i, name in enumerate(lmk.names):
        (out / f"{name}.json").write_text(json.dumps(lmk.view_dict(i)) + "\n")
    return out / NPZ_FILE


def load_landmarks(path: str | Path) -> Landmarks:
    """Read landmarks written by :func:`save_landmarks` (the folder or its ``landmarks.npz``)."""
    path = Path(path)
    if path.is_dir():
        path = path / NPZ_FILE
    if not path.is_file():
        raise ValueError(f"{path}: no landmarks file")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("points", "confidence", "has_face") if k not in z.files]
            if missing:
                raise ValueError(f"{path}: missing key(s) {missing}")
            names = [str(s) for s in z["names"]] if "names" in z.files else []
            backend = str(z["backend"]) if "backend" in z.files else "unknown"
            arrays = {k: z[k] for k in ("points", "confidence", "has_face")}
    except ValueError:
        raise
    except Exception as exc:  # noqa: BLE001
        raise ValueError(f"{path}: not a readable landmarks .npz ({exc})") from exc
    try:
        return Landmarks(**arrays, names=names, backend=backend)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc


def landmarks_preview(image: np.ndarray, points: np.ndarray, confidence: np.ndarray | None = None, *,
                      color: tuple[int, int, int] = (0, 255, 0), radius: int | None = None) -> np.ndarray:
    """Draw 68 landmarks (and their iBUG contours) on a copy of an RGB image.

    Args:
        image: (H, W, 3) uint8 RGB (or (H, W) grey).
        points: (68, 2) pixels; NaN points are skipped.
        confidence: optional (68,); points with confidence 0 are drawn as hollow red circles.
    Returns:
        (H, W, 3) uint8 RGB.
    """
    import cv2

    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim not in (2, 3):
        raise ValueError(f"io/landmarks.py landmarks_preview: image must be uint8 (H, W[, 3]), got {img.shape} {img.dtype}")
    out = np.ascontiguousarray(np.repeat(img[:, :, None], 3, 2) if img.ndim == 2 else img[:, :, :3]).copy()
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    conf = np.ones(len(pts)) if confidence is None else np.asarray(confidence, dtype=np.float64).reshape(-1)
    r = radius if radius is not None else max(1, round(min(out.shape[:2]) / 256))
    ok = np.all(np.isfinite(pts), 1)
    shift = 4  # sub-pixel drawing
    ip = np.round(np.nan_to_num(pts) * (1 << shift)).astype(np.int64)
    if len(pts) == NUM_LANDMARKS:
        for a, b, closed in CONTOURS:
            idx = [i for i in range(a, b + 1) if ok[i] and conf[i] > 0]
            if len(idx) > 1:
                cv2.polylines(out, [ip[idx].astype(np.int32)], closed, color, 1, cv2.LINE_AA, shift)
    for i in np.flatnonzero(ok):
        c = tuple(int(v) for v in ip[i])
        if conf[i] > 0:
            cv2.circle(out, c, r << shift, color, -1, cv2.LINE_AA, shift)
        else:
            cv2.circle(out, c, r << shift, (255, 0, 0), 1, cv2.LINE_AA, shift)
    return out
