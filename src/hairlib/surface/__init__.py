"""Visible hair surface from the hair and bust SDFs: marching cubes plus visibility
(supplement, "Visible surface extraction")."""

from __future__ import annotations

from pathlib import Path


def extract_visible_surface(coarse_dir: Path, scene_dir: Path, out: Path) -> None:
    raise NotImplementedError("visible hair surface extraction is not built yet (no issue filed yet; see ARCHITECTURE.md)")
