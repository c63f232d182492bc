"""Typed configs of the evaluation stage (rules ``baseline``, ``evaluate_strands``, ``tables``).

:class:`StrandMetricConfig` holds the metric's settings (the one place of their defaults: the
schema's ``evaluation`` block only describes the keys); :class:`EvaluationConfig` adds the
reference baselines. ``PROFILES`` differ only in ``max_strands`` (the strands per side).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

_WHERE = "hairlib.metrics"

Baseline = Literal["gt", "gt_offset"]
#: the reference methods that need no reconstruction (config key ``evaluation.baselines``)
BASELINES: tuple[str, ...] = get_args(Baseline)


@dataclass(frozen=True)
class StrandMetricConfig:
    """Settings of the strand metrics."""

    num_points: int = 100
    """Points per strand after arc-length resampling (both sides)."""
    thresholds: tuple[tuple[float, float], ...] = ((2.0, 20.0), (3.0, 30.0), (4.0, 40.0))
    """(distance in mm, angle in degrees) pairs, one output row each."""
    max_strands: int | None = 50000
    """A side with more strands is reduced to this many, drawn at random with ``seed``; None keeps all."""
    seed: int = 0
    """Seed of the strand subset (``default_rng([seed, 0])`` for pred, ``[seed, 1]`` for gt)."""

    def validate(self) -> None:
        if int(self.num_points) < 2:
            raise ValueError(f"{_WHERE}: StrandMetricConfig.num_points must be >= 2, got {self.num_points}")
        if len(self.thresholds) == 0:
            raise ValueError(f"{_WHERE}: StrandMetricConfig.thresholds is empty")
        for d, a in self.thresholds:
            if not (math.isfinite(d) and d > 0):
                raise ValueError(f"{_WHERE}: threshold distance must be a positive number of mm, got {d!r}")
            if not (0 < a <= 90):
                raise ValueError(f"{_WHERE}: threshold angle must lie in (0, 90] deg, got {a!r}")
        if self.max_strands is not None and int(self.max_strands) < 1:
            raise ValueError(f"{_WHERE}: StrandMetricConfig.max_strands must be >= 1 or None, got {self.max_strands}")


@dataclass(frozen=True)
class EvaluationConfig(StrandMetricConfig):
    """The evaluation stage: the strand metric's settings plus the reference baselines."""

    baselines: tuple[Baseline, ...] = BASELINES
    """Reference methods evaluated for every subject with ground truth: 'gt' (the ground truth
    itself, the metric's upper bound) and 'gt_offset' (moved rigidly by ``offset_mm``)."""
    offset_mm: float = 2.5
    """Length of the rigid move of the 'gt_offset' baseline, millimetres (2.5 mm scores 0 at the
    2 mm threshold and 100 at 3 and 4 mm)."""
    offset_direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    """Direction of the 'gt_offset' move in the subject's frame (normalised; non-zero)."""

    def validate(self) -> None:
        super().validate()
        if len(set(self.baselines)) != len(self.baselines):
            raise ValueError(f"config key 'evaluation.baselines': duplicates in {list(self.baselines)}")
        if not (math.isfinite(self.offset_mm) and self.offset_mm > 0):
            raise ValueError(f"config key 'evaluation.offset_mm': must be > 0, got {self.offset_mm!r}")
        if not all(math.isfinite(v) for v in self.offset_direction) or not any(self.offset_direction):
            raise ValueError(f"config key 'evaluation.offset_direction': {list(self.offset_direction)} "
                             "is not a non-zero 3-vector")

    def metric(self) -> StrandMetricConfig:
        """The :class:`StrandMetricConfig` part (what ``evaluate_strands`` reads)."""
        return StrandMetricConfig(num_points=self.num_points, thresholds=self.thresholds,
                                  max_strands=self.max_strands, seed=self.seed)


PROFILES: dict[str, EvaluationConfig] = {
    "test": EvaluationConfig(max_strands=1000),
    "preview": EvaluationConfig(max_strands=10000),
    # the paper evaluates with 50,000 strands a side (supplement, "Evaluation protocol")
    "paper": EvaluationConfig(max_strands=50000),
}
