"""Per-view preprocessing: masks, Gabor orientation maps, landmarks (issue #3); video frames and COLMAP (issue #4)."""

from __future__ import annotations

from pathlib import Path


def compute_masks(scene_dir: Path, out_dir: Path, backend: str) -> None:
    """Hair and bust masks per view (backends 'provided', 'onnx', 'learned')."""
    raise NotImplementedError("mask preprocessing is issue #3 (not built yet)")


def compute_orientation(scene_dir: Path, out_dir: Path) -> None:
    """Gabor orientation maps (angle, variance, confidence) per view: see ``orientation.py``."""
    from .orientation import compute_orientation_dir

    compute_orientation_dir(scene_dir, out_dir)


def detect_landmarks(scene_dir: Path, out_dir: Path, backend: str) -> None:
    """68-point iBUG landmarks per view."""
    raise NotImplementedError("facial landmarks are issue #3 (not built yet)")


def select_frames(video: Path, out_dir: Path, num_frames: int) -> None:
    """Sharp, evenly spread frames of a phone video."""
    raise NotImplementedError("video frame selection is issue #4 (not built yet)")


def run_colmap(frames_dir: Path, out_dir: Path) -> None:
    """Structure from motion with pycolmap, written as a scene folder."""
    raise NotImplementedError("COLMAP structure from motion is issue #4 (not built yet)")
