"""One Stage II table from tidy metric CSVs (the workflow's ``results/<subject>/eval/<method>.csv``,
``fine_oracle_preview.py`` and ``vae_ceiling.py`` outputs) and ``fine_study.py`` studies (their last step),
each under a label that becomes its method name; written in the paper's layout (``hairlib.metrics.tables``).

    .venv/bin/python benchmarks/fine_ablation_table.py --out benchmarks/reports/fine_ablation/table_d777f67 \
        --csv fine=runs_d777f67/eval/synth_straight_medium_fine.csv --study "fine seed 1=.../study.json"
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import pandas as pd

THRESHOLDS = ((2.0, 20.0), (3.0, 30.0), (4.0, 40.0))


def study_rows(path: Path, label: str) -> pd.DataFrame:
    """Tidy rows (subject, method, d_mm, a_deg, precision, recall, fscore) of a study's last step."""
    d = json.loads(path.read_text())
    r = d["rows"][-1]
    return pd.DataFrame([{"subject": d["subject"], "method": label, "d_mm": dm, "a_deg": da,
                          "precision": r[f"P_{dm:g}/{da:g}"], "recall": r[f"R_{dm:g}/{da:g}"],
                          "fscore": r[f"F_{dm:g}/{da:g}"]} for dm, da in THRESHOLDS])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--csv", action="append", default=[], help="LABEL=tidy.csv (LABEL empty: keep its methods)")
    ap.add_argument("--study", action="append", default=[], help="LABEL=study.json")
    ap.add_argument("--mean", action="append", default=[],
                    help="LABEL=SUBJECT:METHOD,METHOD,...: a row of the mean precision / recall / F of those methods")
    ap.add_argument("--out", type=Path, required=True, help="output stem (.csv, .md, .tex)")
    a = ap.parse_args()
    from hairlib.metrics.tables import TIDY_COLUMNS, write_tables

    frames = []
    for item in a.csv:
        label, path = item.split("=", 1)
        df = pd.read_csv(path)
        if label:
            df["method"] = label
        frames.append(df)
    frames += [study_rows(Path(p), label) for label, p in (s.split("=", 1) for s in a.study)]
    if not frames:
        raise SystemExit("fine_ablation_table.py: give at least one --csv or --study")
    allrows = pd.concat(frames, ignore_index=True)
    for item in a.mean:
        label, rest = item.split("=", 1)
        subject, methods = rest.split(":", 1)
        names = methods.split(",")
        sel = allrows[(allrows.subject == subject) & allrows.method.isin(names)]
        found = set(sel.method)
        if found != set(names):
            raise SystemExit(f"--mean {item!r}: no rows for {sorted(set(names) - found)} of subject {subject}")
        m = sel.groupby(["d_mm", "a_deg"], as_index=False)[["precision", "recall", "fscore"]].mean()
        m.insert(0, "method", label)
        m.insert(0, "subject", subject)
        frames.append(m)
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for k, df in enumerate(frames):
            p = Path(tmp) / f"{k}.csv"
            df.reindex(columns=list(TIDY_COLUMNS)).to_csv(p, index=False)  # studies: no Chamfer (empty)
            paths.append(p)
        write_tables(paths, a.out.with_suffix(".csv"), a.out.with_suffix(".md"), a.out.with_suffix(".tex"))
    print(a.out.with_suffix(".md").read_text())


if __name__ == "__main__":
    main()
