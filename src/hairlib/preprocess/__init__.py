"""Per-view preprocessing: masks, Gabor orientation maps, landmarks (issue #3); video frames and COLMAP (issue #4)."""

from __future__ import annotations

from pathlib import Path


def compute_masks(scene_dir: Path, out_dir: Path, backend: str, **opts) -> None:
    """Hair and bust masks per view (backends 'provided', 'onnx', 'learned'): ``masks.py``."""
    from .masks import compute_masks_dir

    compute_masks_dir(scene_dir, out_dir, backend, **opts)


def compute_orientation(scene_dir: Path, out_dir: Path) -> None:
    """Gabor orientation maps (angle, variance, confidence) per view: see ``orientation.py``."""
    from .orientation import compute_orientation_dir

    compute_orientation_dir(scene_dir, out_dir)


def detect_landmarks(scene_dir: Path, out_dir: Path, backend: str, **opts) -> None:
    """68-point iBUG landmarks per view: ``landmarks.py``."""
    from .landmarks import detect_landmarks_dir

    detect_landmarks_dir(scene_dir, out_dir, backend, **opts)


def select_frames(video: Path, out_dir: Path, num_frames: int) -> None:
    """Sharp, evenly spread frames of a phone video (``frames.py``)."""
    from .normalise import select_frames_dir

    select_frames_dir(video, out_dir, num_frames)


def run_colmap(frames_dir: Path, out_dir: Path) -> None:
    """Structure from motion with pycolmap on the selected frames, written as a scene folder
    (``colmap.py``, ``normalise.py``; SfM units until the head fit gives metric scale)."""
    from .normalise import build_video_scene

    build_video_scene(frames_dir, out_dir, work_dir=Path(out_dir).parent / "colmap", overwrite=True)
