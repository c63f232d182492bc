"""Markdown table of benchmarks/fine_study.py results: one row per study and evaluation step.

    .venv/bin/python benchmarks/fine_study_table.py benchmarks/reports/fine_study/study_*.json \
        --md benchmarks/reports/fine_study/README_table.md
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("studies", nargs="+", type=Path, help="study.json files")
    ap.add_argument("--md", type=Path, default=None)
    a = ap.parse_args()
    lines = ["| study | subject | method | overrides | step | F 2/20 | R 2/20 | F 3/30 | P 3/30 | R 3/30 | F 4/40 | R 4/40 "
             "| length m | abs cos beta | fit s |",
             "| :-- | :-- | :-- | :-- | --: | --: | --: | --: | --: | --: | --: | --: | --: | --: | --: |"]
    for p in a.studies:
        d = json.loads(p.read_text())
        ov = json.dumps(d["overrides"], separators=(",", ":")).replace("|", "/")
        name = p.parent.name if p.stem == "study" else p.stem
        for r in d["rows"]:
            opt = lambda k: f"{r[k]:.3f}" if k in r else "-"  # noqa: E731  (baselines: no fit, no length)
            lines.append(f"| {name} | {d['subject']} | {d['method']} | `{ov}` | {r['step']} | {r['F_2/20']:.1f} | "
                         f"{r['R_2/20']:.1f} | {r['F_3/30']:.1f} | {r['P_3/30']:.1f} | {r['R_3/30']:.1f} | "
                         f"{r['F_4/40']:.1f} | {r['R_4/40']:.1f} | {opt('strand_length_m')} | {opt('abs_cos_beta')} | "
                         f"{r['fit_seconds']:.0f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if a.md:
        a.md.write_text(text)


if __name__ == "__main__":
    main()
