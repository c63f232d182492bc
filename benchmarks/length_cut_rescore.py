"""Finished Stage II strands cut at the plausible maximum length and re-scored (issue #16): what the
export's ``fine.length_trim`` changes for a fit exported before it (the cut reads only the exported
strands, f_hair and the scalp, so the fit need not run again).

    .venv/bin/python benchmarks/length_cut_rescore.py STRANDS.hair RESULTS/SUBJECT OUT.json \
        --subject synth_straight_medium --method geom

The strands (already cut inside the bust by the rule or ``fine_study.py``) are cut at l_max as
``hairlib.fine.export.cut_for_export`` cuts them (preview config; l_max from RESULTS/SUBJECT/coarse/hair_sdf.npz
and the scalp texels of the head fit), and scored as ``fine_study.py`` scores (``score_row``). OUT.json
has ``fine_study.py``'s layout (one row), for ``fine_ablation_table.py --study``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info  # noqa: E402
from fine_study import score_row  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("strands", type=Path)
    ap.add_argument("subject_dir", type=Path, help="results/SUBJECT of the run the strands were fitted on")
    ap.add_argument("out", type=Path)
    ap.add_argument("--subject", required=True)
    ap.add_argument("--method", required=True)
    a = ap.parse_args()

    from hairlib.coarse.grids import load_grid
    from hairlib.fine.config import PROFILES
    from hairlib.fine.decode import load_fitted_head
    from hairlib.fine.export import export_max_length, texel_roots, trim_to_length
    from hairlib.io.strands import read_strands
    from hairlib.pipeline.evaluate import find_gt_strands

    cfg = PROFILES["preview"]
    s = read_strands(a.strands)
    head, verts = load_fitted_head(a.subject_dir / "head")
    roots = texel_roots(head, verts, cfg.texture_resolution).points.numpy()
    f_hair = load_grid(a.subject_dir / "coarse" / "hair_sdf.npz")
    l_max = export_max_length(f_hair, roots, cfg)
    cut, n_cut = trim_to_length(s, l_max)
    row = {"step": None, "export_max_length_m": l_max, "strands_cut_at_max_length": n_cut,
           "strands": int(s.num_strands), "points_before": int(s.counts.sum()), "points_after": int(cut.counts.sum()),
           **score_row(cut, read_strands(find_gt_strands(a.subject_dir / "scene")), a.subject, a.method)}
    report = {"subject": a.subject, "method": a.method, "strands": str(a.strands), "rows": [row],
              "machine": machine_info(), "command": "python benchmarks/length_cut_rescore.py " + " ".join(sys.argv[1:])}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(row))


if __name__ == "__main__":
    main()
