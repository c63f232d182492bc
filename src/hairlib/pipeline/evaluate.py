"""Entry functions of the evaluation rules: baseline, evaluate_strands, tables."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .common import atomic_file, resolve_config

log = logging.getLogger("hairlib")

def find_gt_strands(scene_dir: str | Path) -> Path:
    """The ground-truth strands file of a scene folder (``gt/strands.<ext>``)."""
    from ..io.strands import SUPPORTED_EXTENSIONS

    gt = Path(scene_dir) / "gt"
    for ext in SUPPORTED_EXTENSIONS:
        if (gt / f"strands{ext}").is_file():
            return gt / f"strands{ext}"
    raise ValueError(f"{gt}: no ground-truth strands file (gt/strands.<ext> with ext in {list(SUPPORTED_EXTENSIONS)})")


def baseline(scene_dir: str | Path, method: str, out: str | Path, *, offset_mm: float = 2.5,
             direction: Sequence[float] = (1.0, 0.0, 0.0)) -> Path:
    """Rule ``baseline``: reference predictions that need no reconstruction.

    'gt' is the ground truth itself (upper bound: 100 at every threshold); 'gt_offset' is the
    ground truth moved rigidly by ``offset_mm`` along ``direction`` (a known degradation: with
    2.5 mm it scores 0 at 2 mm and 100 at 3 and 4 mm).
    """
    from ..io.strands import read_strands, write_strands
    from ..io.strandset import StrandSet
    from ..metrics.config import BASELINES

    if method not in BASELINES:
        raise ValueError(f"baseline: unknown method {method!r} (config key 'evaluation.baselines': one of {list(BASELINES)})")
    gt = read_strands(find_gt_strands(scene_dir))
    if method == "gt":
        pred = gt
    elif method == "gt_offset":
        d = np.asarray(direction, dtype=np.float64)
        if d.shape != (3,) or not np.isfinite(d).all() or np.linalg.norm(d) == 0:
            raise ValueError(f"config key 'evaluation.offset_direction': {list(direction)} is not a non-zero 3-vector")
        shift = (d / np.linalg.norm(d) * offset_mm / 1000.0).astype(np.float32)
        pred = StrandSet(gt.points + shift, gt.counts, gt.thickness, gt.transparency, gt.colors,
                         info=f"ground truth moved {offset_mm} mm")
    else:
        raise ValueError(f"baseline: unknown method {method!r} (expected 'gt' or 'gt_offset')")
    out = Path(out)
    tmp = atomic_file(out)
    write_strands(tmp, pred)
    tmp.replace(out)
    log.info("baseline %s: %d strands -> %s", method, pred.num_strands, out)
    return out


def evaluate(pred_path: str | Path, gt_path: str | Path, subject: str, method: str, out_csv: str | Path,
             settings: Any = None, *, threads: int | None = None):
    """Rule ``evaluate_strands``: precision / recall / F-score and Chamfer of one prediction.

    ``gt_path`` may be a strands file or a scene folder holding ``gt/strands.*``. ``settings``: a
    :class:`hairlib.metrics.config.StrandMetricConfig` or a dict of its fields (unset: its
    defaults); written as ``<out_csv stem>.config.json``. ``threads``: the searches' worker threads.
    Returns the tidy table it wrote.
    """
    from ..io.strands import read_strands
    from ..metrics.config import StrandMetricConfig
    from ..metrics.strands import evaluate_strands, set_workers
    from ..stage_config import write_config

    gt_path = Path(gt_path)
    if gt_path.is_dir():
        gt_path = find_gt_strands(gt_path)
    cfg = resolve_config(dict(settings or {}), StrandMetricConfig, "evaluation")
    set_workers(threads)  # the rule's threads
    write_config(cfg, Path(out_csv).with_suffix(".config.json"))
    pred, gt = read_strands(pred_path), read_strands(gt_path)
    log.info("evaluating %s (%d strands) against %s (%d strands)", pred_path, pred.num_strands, gt_path, gt.num_strands)
    df = evaluate_strands(pred, gt, subject=subject, method=method, config=cfg)
    out_csv = Path(out_csv)
    tmp = atomic_file(out_csv)
    df.to_csv(tmp, index=False, float_format="%.4f")
    tmp.replace(out_csv)
    log.info("\n%s", df.to_string(index=False))
    return df


def tables(csvs: Sequence[str | Path], out_csv: str | Path, out_md: str | Path, out_tex: str | Path) -> None:
    """Rule ``tables``: the tidy table across subjects and methods, and its paper-layout renders."""
    from ..metrics.tables import write_tables

    write_tables([Path(c) for c in csvs], Path(out_csv), Path(out_md), Path(out_tex))
    log.info("tables written: %s, %s, %s", out_csv, out_md, out_tex)

