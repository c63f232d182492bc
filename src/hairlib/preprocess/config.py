"""Typed configs of the preprocessing stages, one instance per profile: video frame selection and
structure from motion (rules ``frames`` and ``colmap``, :data:`VIDEO_PROFILES`) and the learned mask
backend's network (rule ``segnet``, :data:`SEGNET_PROFILES`). Defaults are the ``preview`` values.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from hairlib.preprocess.seg_data import SegDataConfig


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


# ------------------------------------------------------------------------ segnet
@dataclass(frozen=True)
class SegNetConfig:
    """The 'learned' mask backend's U-Net and its training on synthetic renders (``hairlib.preprocess.segnet``)."""

    data: SegDataConfig = field(default_factory=lambda: SegDataConfig(num_subjects=30))
    """synthetic training data (``hairlib.preprocess.seg_data``; its ``seed`` is set from ``seed``)."""
    held_out_subjects: int = 4
    """last subjects never trained on (the IoU report's data)."""
    input_size: int = 96
    """network input, pixels (letterboxed square)."""
    channels: tuple[int, ...] = (16, 32, 48, 64)
    """U-Net channels per level."""
    steps: int = 2000
    """optimisation steps."""
    batch: int = 8
    """images per step."""
    lr: float = 3e-3
    """peak learning rate (Adam, one-cycle)."""
    ckpt_every: int = 100
    """steps between checkpoints."""
    seed: int = 0
    """seed of data, sampling and initialisation."""

    def validate(self) -> None:
        if not 0 < self.held_out_subjects < self.data.num_subjects:
            raise ValueError(f"config key 'segnet': needs 0 < held_out_subjects ({self.held_out_subjects}) "
                             f"< data.num_subjects ({self.data.num_subjects})")
        self.data.validate()


SEGNET_PROFILES: dict[str, SegNetConfig] = {
    "test": SegNetConfig(data=SegDataConfig(num_subjects=2, views_per_subject=4, size=64, num_strands=300, num_points=16,
                                            spp=4, mask_spp=2),
                         held_out_subjects=1, input_size=64, channels=(8, 16, 24, 32), steps=80, batch=6, lr=4e-3,
                         ckpt_every=30),
    "preview": SegNetConfig(data=SegDataConfig(num_subjects=30, views_per_subject=6, size=128, num_strands=2000,
                                               num_points=32, spp=8, mask_spp=4)),
    "paper": SegNetConfig(data=SegDataConfig(num_subjects=240, views_per_subject=8, size=192, num_strands=3000,
                                             num_points=48, spp=16, mask_spp=8),
                          held_out_subjects=16, input_size=192, channels=(16, 32, 64, 64), steps=20000, batch=16,
                          lr=3e-3, ckpt_every=1000),
}
