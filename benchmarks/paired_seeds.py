"""Paired seed-by-seed comparison of two Stage II methods from a table CSV of ``fine_ablation_table.py``.

Methods are rows named ``<method>_seed<N>``; the seeds both methods have are paired. For each threshold
it reports each method's F and recall per seed, their means and standard deviations over seeds, and the
paired differences A - B with their mean, standard deviation and standard error (SD / sqrt(n)).

    .venv/bin/python benchmarks/paired_seeds.py benchmarks/reports/fine_ablation/table_01ec14f.csv \
        --subject synth_straight_medium --pair fine geom --pair fine fine_no_prior \
        --json benchmarks/reports/fine_ablation/paired_01ec14f_straight.json
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd


def seeds_of(df: pd.DataFrame, subject: str, method: str) -> dict[int, pd.DataFrame]:
    """Rows of ``method_seed<N>`` on ``subject``, by seed N."""
    out: dict[int, pd.DataFrame] = {}
    pat = re.compile(rf"^{re.escape(method)}_seed(\d+)$")
    for name, rows in df[df["subject"] == subject].groupby("method"):
        m = pat.match(str(name))
        if m:
            out[int(m.group(1))] = rows.set_index(["d_mm", "a_deg"])
    return out


def _stats(x: np.ndarray) -> dict:
    sd = float(np.std(x, ddof=1)) if len(x) > 1 else float("nan")
    return {"mean": round(float(np.mean(x)), 2), "sd": round(sd, 2), "se": round(sd / np.sqrt(len(x)), 2)}


def compare(df: pd.DataFrame, subject: str, a: str, b: str) -> dict:
    """The paired comparison of methods ``a`` and ``b`` on ``subject`` (F and recall, percent)."""
    sa, sb = seeds_of(df, subject, a), seeds_of(df, subject, b)
    seeds = sorted(set(sa) & set(sb))
    if not seeds:
        raise ValueError(f"{subject}: no seed has both {a}_seed<N> and {b}_seed<N> rows")
    out: dict = {"subject": subject, "a": a, "b": b, "seeds": seeds, "thresholds": {}}
    for d_mm, a_deg in sa[seeds[0]].index:
        t: dict = {}
        for col in ("fscore", "recall"):
            xa = np.array([float(sa[s].loc[(d_mm, a_deg), col]) for s in seeds])
            xb = np.array([float(sb[s].loc[(d_mm, a_deg), col]) for s in seeds])
            t[col] = {a: [round(v, 2) for v in xa], b: [round(v, 2) for v in xb],
                      f"{a}_stats": _stats(xa), f"{b}_stats": _stats(xb),
                      "diff": [round(v, 2) for v in xa - xb], "diff_stats": _stats(xa - xb)}
        out["thresholds"][f"{d_mm:g}/{a_deg:g}"] = t
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("table", type=Path, help="tidy CSV of fine_ablation_table.py")
    ap.add_argument("--subject", action="append", required=True)
    ap.add_argument("--pair", nargs=2, action="append", required=True, metavar=("A", "B"))
    ap.add_argument("--json", type=Path, required=True)
    args = ap.parse_args()
    df = pd.read_csv(args.table)
    res = [compare(df, s, a, b) for s in args.subject for a, b in args.pair]
    args.json.write_text(json.dumps({"table": str(args.table), "comparisons": res}, indent=2) + "\n")
    for r in res:
        line = [f"{r['subject']} {r['a']} - {r['b']} (seeds {r['seeds']}):"]
        for k, t in r["thresholds"].items():
            st = t["fscore"]["diff_stats"]
            line.append(f"F {k} {st['mean']:+.1f} (SD {st['sd']:.1f}, SE {st['se']:.1f})")
        print(" ".join(line))


if __name__ == "__main__":
    main()
