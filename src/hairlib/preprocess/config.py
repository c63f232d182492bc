"""Typed config of video frame selection and structure from motion (rules ``frames`` and ``colmap``),
one instance per profile (:data:`VIDEO_PROFILES`; defaults are the ``preview`` values). The learned
mask backend's network has its own (:mod:`hairlib.preprocess.segnet_config`), so that the video rules'
fingerprints do not include the synthetic renderer its data come from.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


# ------------------------------------------------------------------------ video
@dataclass(frozen=True)
class VideoConfig:
    """Frame selection and SfM of a 'video' subject (config key ``subjects[].video``; issue #4)."""

    num_frames: int = 60
    """frames to select (K; the paper: 60 equally spaced around the subject)."""
    spread: Literal["time", "angle"] = "time"
    """'time' (the sharp frames nearest K instants evenly spaced in time) or 'angle' (a first COLMAP
    pass on a subsample, then K equally spaced viewing azimuths, as the paper means)."""
    max_height: int | None = None
    """downscale selected frames taller than this (pixels); None keeps the video's size."""
    min_sharpness: float = 0.5
    """a frame is blurred when its variance of the Laplacian is below this fraction of its neighbours' median."""
    blur_quantile: float = 0.0
    """also drop this lowest fraction of the video's sharpness scores (0 = off)."""
    rotate: Literal[0, 90, 180, 270] = 0
    """extra clockwise rotation (degrees) for videos whose rotation tag the decoder ignores."""
    matcher: Literal["sequential", "exhaustive"] = "sequential"
    """COLMAP matching: 'sequential' (circular window, loop closure for an orbit) or 'exhaustive' (all pairs)."""
    camera_model: Literal["SIMPLE_RADIAL", "PINHOLE"] = "SIMPLE_RADIAL"
    """shared COLMAP camera ('SIMPLE_RADIAL' is undistorted to PINHOLE afterwards)."""

    def validate(self) -> None:
        if not 8 <= self.num_frames <= 999:
            raise ValueError(f"config key 'video.num_frames': must lie in [8, 999], got {self.num_frames}")
        if self.max_height is not None and self.max_height < 64:
            raise ValueError(f"config key 'video.max_height': must be >= 64, got {self.max_height}")
        for k in ("min_sharpness", "blur_quantile"):
            if not 0.0 <= getattr(self, k) < 1.0:
                raise ValueError(f"config key 'video.{k}': must lie in [0, 1), got {getattr(self, k)}")

    def frames_options(self) -> dict:
        """Keyword arguments of ``hairlib.preprocess.frames.select_frames`` besides ``num_frames``."""
        return {"spread": self.spread, "max_height": self.max_height, "min_sharpness": self.min_sharpness,
                "blur_quantile": self.blur_quantile, "rotate": self.rotate}

    def colmap_options(self) -> dict:
        """Keyword arguments of ``hairlib.preprocess.normalise.build_video_scene`` from this config."""
        return {"matcher": self.matcher, "camera_model": self.camera_model}


VIDEO_PROFILES: dict[str, VideoConfig] = {
    "test": VideoConfig(num_frames=16),
    "preview": VideoConfig(num_frames=60),
    # supplement, "Monocular videos": 60 frames equally spaced around the subject
    "paper": VideoConfig(num_frames=60),
}
