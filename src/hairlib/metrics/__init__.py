"""Evaluation against ground truth: strand precision / recall / F-score, Chamfer, tables."""

from hairlib.metrics.strands import (
    METRIC_COLUMNS,
    TIDY_COLUMNS,
    StrandMetricConfig,
    chamfer_metrics,
    correct_points,
    evaluate_strands,
    point_tangents,
    strand_metrics,
)
from hairlib.metrics.tables import collect, paper_table, to_latex, to_markdown, write_tables

__all__ = [
    "METRIC_COLUMNS", "TIDY_COLUMNS", "StrandMetricConfig", "chamfer_metrics", "correct_points",
    "evaluate_strands", "point_tangents", "strand_metrics",
    "collect", "paper_table", "to_latex", "to_markdown", "write_tables",
]
