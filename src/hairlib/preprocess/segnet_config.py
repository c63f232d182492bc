"""Typed config of the learned mask backend's network and its training (rule ``segnet``), one instance
per profile (:data:`SEGNET_PROFILES`; defaults are the ``preview`` values)."""

from __future__ import annotations

from dataclasses import dataclass, field

from hairlib.preprocess.seg_data import SegDataConfig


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
