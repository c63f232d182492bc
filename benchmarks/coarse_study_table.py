"""Markdown table of coarse_study.py runs: one row per study.json, the issue #13 columns.

    .venv/bin/python benchmarks/coarse_study_table.py /work/exp/coarse/*/study.json \
        > benchmarks/reports/coarse_study/table.md
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

COLS = ("hair_iou", "bust_iou", "bust_chamfer_mm", "coverage", "tightness", "orient_median_deg", "gabor_median_deg",
        "surface_recall", "surface_precision")


def row(path: Path) -> str:
    s = json.loads(path.read_text())
    m = s["metrics"]
    sets = ", ".join(f"{k}={json.dumps(v)}" for k, v in s["overrides"].items()) or "(preview)"
    ch = s.get("chamfer_terms_mm", {})
    cells = [path.parent.name, s["subject"].replace("synth_", ""), sets]
    cells += [f"{m[c]:.3f}" if c not in ("bust_chamfer_mm", "orient_median_deg", "gabor_median_deg")
              else f"{m[c]:.1f}" for c in COLS]
    cells += [f"{ch.get('gt_to_pred_mm', float('nan')):.1f} / {ch.get('pred_to_gt_mm', float('nan')):.1f}",
              f"{s['train_seconds']:.0f}"]
    return "| " + " | ".join(cells) + " |"


def main() -> None:
    paths = [Path(p) for p in sys.argv[1:]]
    head = ["run", "subject", "overrides", *COLS, "bust gt->pred / pred->gt mm", "train s"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for p in paths:
        print(row(p))


if __name__ == "__main__":
    main()
