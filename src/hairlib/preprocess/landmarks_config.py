"""The landmarks stage's typed config (:class:`LandmarksConfig`, config key ``subjects[<id>].landmarks``).

68-point iBUG landmarks of every view (:mod:`hairlib.preprocess.landmarks`). The workflow resolves
``backend: auto`` by the subject's kind before the rule runs (``landmark_backend`` in
``workflow/rules/common.smk``), so the config a rule receives and records names the backend used.
This module imports nothing but the standard library.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

LandmarkBackend = Literal["auto", "synthetic", "provided", "mediapipe"]


@dataclass(frozen=True)
class LandmarksConfig:
    """Settings of rule ``landmarks``; the three profiles are equal (no size depends on the profile)."""

    backend: LandmarkBackend = "auto"
    """'auto' (synthetic for synthetic subjects and synthetic videos, mediapipe otherwise; resolved
    by the workflow), 'synthetic' (projected ground truth with pixel noise), 'provided' (NNN.txt /
    NNN.npy files in ``path``), 'mediapipe' (face mesh mapped to 68 points, in its own venv)."""
    path: str | None = None
    """'provided': folder of NNN.txt (68 lines 'x y [confidence]') or NNN.npy files (required then)."""
    noise_px: float = 2.0
    """'synthetic': standard deviation of the Gaussian noise per pixel coordinate, px."""
    seed: int = 0
    """'synthetic': noise seed (the workflow adds the global seed)."""
    min_visible: int = 34
    """'synthetic': fewest visible (unoccluded, in-image) points for a view to count as having a face."""
    min_detection_confidence: float = 0.5
    """'mediapipe': face-mesh detection threshold, in (0, 1)."""
    timeout_s: float = 600.0
    """'mediapipe': limit of the MediaPipe worker subprocess (all views together), seconds."""

    def validate(self) -> None:
        """Raise ValueError naming the config key of a value out of range."""
        if not self.noise_px >= 0:
            raise ValueError(f"config key 'landmarks.noise_px': must be >= 0, got {self.noise_px!r}")
        if not 1 <= self.min_visible <= 68:
            raise ValueError(f"config key 'landmarks.min_visible': must be in [1, 68], got {self.min_visible}")
        if not 0.0 < self.min_detection_confidence < 1.0:
            raise ValueError("config key 'landmarks.min_detection_confidence': must be in (0, 1), got "
                             f"{self.min_detection_confidence!r}")
        if not self.timeout_s > 0:
            raise ValueError(f"config key 'landmarks.timeout_s': must be > 0, got {self.timeout_s!r}")

    def options(self, venv: str | None = None) -> dict[str, Any]:
        """Keyword arguments of :func:`hairlib.preprocess.landmarks.detect_landmarks_dir` for the
        (resolved) backend; ``venv`` is the MediaPipe venv (workflow key ``mediapipe_venv``).

        Raises:
            ValueError: backend 'auto' (not resolved) or 'provided' without ``path``.
        """
        if self.backend == "auto":
            raise ValueError("config key 'landmarks.backend': 'auto' must be resolved to synthetic, provided or "
                             "mediapipe before the landmarks run (the workflow does so by the subject's kind)")
        if self.backend == "synthetic":
            return {"noise_px": float(self.noise_px), "seed": int(self.seed), "min_visible": int(self.min_visible)}
        if self.backend == "provided":
            if not self.path:
                raise ValueError("config key 'landmarks.path' is required for backend 'provided'")
            return {"landmarks_dir": self.path}
        return {"venv": venv, "min_detection_confidence": float(self.min_detection_confidence),
                "timeout_s": float(self.timeout_s)}


PROFILES: dict[str, LandmarksConfig] = {"test": LandmarksConfig(), "preview": LandmarksConfig(),
                                        "paper": LandmarksConfig()}
