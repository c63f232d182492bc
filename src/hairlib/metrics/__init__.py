"""Evaluation against ground truth: strand precision / recall / F-score, Chamfer, tables.

Names load on first use (PEP 562), so ``hairlib.metrics.config`` (the stage's typed config, read
when the workflow is parsed) does not pull in pandas and the KD-trees.
"""

from __future__ import annotations

import importlib

_NAMES = {
    "METRIC_COLUMNS": "strands", "TIDY_COLUMNS": "strands", "chamfer_metrics": "strands",
    "correct_points": "strands", "evaluate_strands": "strands", "point_tangents": "strands",
    "strand_metrics": "strands", "StrandMetricConfig": "config", "EvaluationConfig": "config",
    "collect": "tables", "paper_table": "tables", "to_latex": "tables", "to_markdown": "tables",
    "write_tables": "tables",
}
__all__ = sorted(_NAMES)


def __getattr__(name: str):
    if name in _NAMES:
        return getattr(importlib.import_module(f"{__name__}.{_NAMES[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
