"""Finished Stage II strands cut again by another f_bust and re-scored (issue #16): what a new Stage I
bust changes for a fit whose training did not use it (``geom`` reads f_hair, beta and S, which did not
change; only the export's cut inside the bust reads f_bust).

    .venv/bin/python benchmarks/retrim_rescore.py STRANDS.hair BUST_SDF.npz SCENE_DIR OUT.json \
        --subject synth_straight_medium --method geom [--depth 0.002]

Each strand is cut before its first point deeper than ``--depth`` inside the new f_bust, as the rule's
export cuts (``hairlib.fine.export.trim_inside_bust``, strand order kept); a strand already cut by an f_bust that agrees
with the new one wherever it was defined comes out as the new one would cut it. Scored as
``fine_study.py`` scores (``score_row``). OUT.json has ``fine_study.py``'s layout (one row), for
``fine_ablation_table.py --study``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info  # noqa: E402
from fine_study import score_row  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("strands", type=Path)
    ap.add_argument("bust", type=Path)
    ap.add_argument("scene", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--subject", required=True)
    ap.add_argument("--method", required=True)
    ap.add_argument("--depth", type=float, default=0.002)
    a = ap.parse_args()

    from hairlib.coarse.grids import load_grid
    from hairlib.io.strands import read_strands
    from hairlib.io.strandset import StrandSet
    from hairlib.pipeline.evaluate import find_gt_strands

    s = read_strands(a.strands)
    f_bust = load_grid(a.bust)
    with torch.no_grad():
        deep = f_bust.query(torch.as_tensor(s.points, dtype=torch.float32)).numpy() < -a.depth
    kept = []
    for i, (o, n) in enumerate(zip(s.offsets, s.counts)):  # the strands' order is kept: the score subsamples
        d = np.flatnonzero(deep[o:o + n])
        first = int(d[0]) if len(d) else int(n)
        if first >= 2:
            kept.append(s.strand(i)[:first])
    cut = StrandSet.from_list(kept)
    row = {"step": None, "strands_before": int(s.num_strands), "strands_after": int(cut.num_strands),
           "points_before": int(s.counts.sum()), "points_after": int(cut.counts.sum()),
           **score_row(cut, read_strands(find_gt_strands(a.scene)), a.subject, a.method)}
    report = {"subject": a.subject, "method": a.method, "strands": str(a.strands), "bust": str(a.bust),
              "rows": [row], "machine": machine_info(),
              "command": "python benchmarks/retrim_rescore.py " + " ".join(sys.argv[1:])}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(row))


if __name__ == "__main__":
    main()
