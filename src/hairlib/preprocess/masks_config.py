"""The masks stage's typed config (:class:`MasksConfig`, config key ``subjects[<id>].masks``).

Hair / bust / person masks of every view (:mod:`hairlib.preprocess.masks`). The workflow resolves
``backend: auto`` by the subject's kind and inputs before the rule runs (``mask_backend`` in
``workflow/rules/common.smk``), so the config a rule receives and records names the backend used.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Literal

from hairlib.preprocess.mask_common import PostprocessConfig
from hairlib.preprocess.masks_portrait import PortraitConfig

MaskBackend = Literal["auto", "provided", "onnx", "learned", "portrait"]


@dataclass(frozen=True)
class MasksConfig:
    """Settings of rule ``masks``; the three profiles are equal (no size depends on the profile)."""

    backend: MaskBackend = "auto"
    """'auto' (provided for synthetic subjects, synthetic videos and multiview folders with
    masks/hair, portrait otherwise; resolved by the workflow), 'provided' (the scene's own masks),
    'onnx' (your segmentation model, see ``onnx``), 'learned' (hairlib's small network trained on
    synthetic renders, rule segnet), 'portrait' (real photos: MediaPipe person segmentation and
    face mesh in the MediaPipe venv, plus the learned network's hair refined by a colour model)."""
    onnx: dict[str, Any] | None = None
    """'onnx': keys of :class:`hairlib.preprocess.masks.OnnxMaskConfig` (model_path, input_size,
    mean, std, channel_order, layout, hair_class_ids, person_class_ids, output); required then."""
    portrait: PortraitConfig = field(default_factory=PortraitConfig)
    """'portrait': :class:`hairlib.preprocess.masks_portrait.PortraitConfig` (person_source,
    min_detection_confidence, timeout_s, refine: keys of ``portrait_refine.RefineConfig``)."""
    post: PostprocessConfig = field(default_factory=PostprocessConfig)
    """Clean-up of every backend's probabilities (threshold, max_hole_frac, min_island_frac:
    fractions of the image area)."""
    min_views: int = 2
    """Fewest views with usable masks; fewer stop the rule with the dropped views and reasons."""

    def validate(self) -> None:
        """Raise ValueError naming the config key of a value out of range or an unknown onnx key."""
        if self.min_views < 1:
            raise ValueError(f"config key 'masks.min_views': must be >= 1, got {self.min_views}")
        if self.onnx is not None:
            from hairlib.preprocess.masks import OnnxMaskConfig

            known = {f.name for f in dataclasses.fields(OnnxMaskConfig)}
            unknown = sorted(set(self.onnx) - known)
            if unknown:
                raise ValueError(f"config key 'masks.onnx': unknown key(s) {unknown}; known: {sorted(known)}")
        self.portrait.validate()
        p = self.post
        if not 0.0 < p.threshold < 1.0 or p.max_hole_frac < 0 or p.min_island_frac < 0:
            raise ValueError(f"config key 'masks.post': threshold in (0, 1) and fractions >= 0, got {p}")

    def options(self) -> dict[str, Any]:
        """Keyword arguments of :func:`hairlib.preprocess.masks.compute_masks_dir` for the (resolved)
        backend, besides the trained network, device and venv that the entry function adds.

        Raises:
            ValueError: backend 'auto' (not resolved) or 'onnx' without ``onnx.model_path``.
        """
        if self.backend == "auto":
            raise ValueError("config key 'masks.backend': 'auto' must be resolved to provided, onnx, learned or "
                             "portrait before the masks run (the workflow does so by the subject's kind)")
        opts: dict[str, Any] = {"post": self.post, "min_views": int(self.min_views)}
        if self.backend == "onnx":
            if not self.onnx or "model_path" not in self.onnx:
                raise ValueError("config key 'masks.onnx' (with model_path) is required for backend 'onnx'")
            opts["onnx"] = dict(self.onnx)
        elif self.backend == "portrait":
            opts["portrait"] = self.portrait
        return opts


PROFILES: dict[str, MasksConfig] = {"test": MasksConfig(), "preview": MasksConfig(), "paper": MasksConfig()}
