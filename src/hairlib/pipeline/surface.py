"""Entry functions of the visible-surface rule (``visible_surface``) and of Stage I's evaluation
(``coarse_metrics``, ``coarse_table``)."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from .common import atomic_output_dir

log = logging.getLogger("hairlib")


def visible_surface(coarse_dir: str | Path, scene_dir: str | Path, head_dir: str | Path, out_dir: str | Path,
                    cfg: Any) -> Path:
    """Rule ``visible_surface``: S from Stage I's grids (``hairlib.surface.extract``), written atomically
    to ``results/{subject}/surface/`` (visible_hair.ply, points.npz, scalp.obj, config.json, metrics.json).

    Args:
        cfg: the resolved :class:`hairlib.surface.config.SurfaceConfig`, or its ``config_dict`` (the
            rule's ``config`` param).
    """
    from ..stage_config import override
    from ..surface.config import SurfaceConfig
    from ..surface.extract import extract_surface

    if isinstance(cfg, dict):
        cfg = override(SurfaceConfig(), {k: v for k, v in cfg.items() if k != "__config__"}, "surface")
    if not isinstance(cfg, SurfaceConfig):
        raise ValueError(f"visible_surface: expected a SurfaceConfig, got {type(cfg).__name__}")
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        extract_surface(coarse_dir, scene_dir, head_dir, tmp, cfg)
    return out_dir


def coarse_metrics(coarse_dir: str | Path, surface_dir: str | Path, scene_dir: str | Path,
                   orientation_dir: str | Path, out_json: str | Path, subject: str) -> Path:
    """Rule ``coarse_metrics``: every Stage I figure of issue #13 for one synthetic subject
    (``hairlib.coarse.evaluate.evaluate_coarse``), written atomically to ``out_json`` (exactly the
    table's columns) with ``<stem>_details.json`` beside it (one-way terms, counts, views, seconds)."""
    from ..coarse.evaluate import evaluate_coarse_details, write_metrics

    m, details = evaluate_coarse_details(coarse_dir, surface_dir, scene_dir, orientation_dir, subject=subject)
    return write_metrics(m, out_json, details)


def coarse_table(metrics_files: list[str | Path], out_csv: str | Path, out_md: str | Path,
                 out_tex: str | Path) -> Path:
    """Rule ``coarse_table``: one row per subject in results/tables/coarse.{csv,md,tex}."""
    from ..coarse.evaluate import write_coarse_table

    write_coarse_table(metrics_files, out_csv, out_md, out_tex)
    return Path(out_csv)
