"""Stage I, coarse volumetric reconstruction: hair SDF, bust SDF, colour and orientation fields
(paper Sec. 3.3). Planned files: fields.py, renderer.py (NeuS), losses.py, trainer.py."""

from __future__ import annotations

from pathlib import Path


def fit_coarse(scene_dir: Path, orientation_dir: Path, head_dir: Path, out_dir: Path, profile: str, device: str) -> None:
    raise NotImplementedError("Stage I coarse reconstruction is not built yet (no issue filed yet; see ARCHITECTURE.md)")
