"""Summary of a finished `make run` in a clone: wall time, job count, steal, where the time went,
Stage I and Stage II tables (the run's own results/tables/), Stage II per-job figures.

    .venv/bin/python benchmarks/make_run_report.py /work/run2 benchmarks/reports/make_run_preview_<commit> \
        --stamps /work/run2     # reads /work/run2.{start,end,rc,commit,stat_start,stat_end,log}

Copies the run's tables (strands, coarse, runtime) and the Stage II logs and metrics into OUT and
writes OUT/summary.json and OUT/summary.md; the hand-written OUT/README.md cites them.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
from datetime import datetime
from pathlib import Path

import pandas as pd


def _stat(path: Path) -> list[int]:
    return [int(x) for x in path.read_text().split()[1:]]


def _timeline(log: str) -> list[dict]:
    """Start and finish time of every job in a Snakemake log (which jobs ran side by side)."""
    t = r"\[(\w{3} \w{3} +\d+ \d\d:\d\d:\d\d \d{4})\]"
    fmt = "%a %b %d %H:%M:%S %Y"
    jobs: dict[str, dict] = {}
    for m in re.finditer(t + r"\n(?:local)?rule (\w+):\n(.*?)\n\s*jobid: (\d+)(.*?)(?=\n\[|\Z)", log, flags=re.S):
        wc = re.search(r"wildcards: (.*)", m.group(5))
        jobs[m.group(4)] = {"jobid": int(m.group(4)), "rule": m.group(2), "wildcards": wc.group(1).strip() if wc else "",
                            "start": datetime.strptime(m.group(1), fmt).isoformat()}
    for m in re.finditer(t + r"\nFinished jobid: (\d+)", log):
        if m.group(2) in jobs:
            jobs[m.group(2)]["end"] = datetime.strptime(m.group(1), fmt).isoformat()
    rows = sorted(jobs.values(), key=lambda r: r["start"])
    for r in rows:
        if "end" in r:
            r["seconds"] = (datetime.fromisoformat(r["end"]) - datetime.fromisoformat(r["start"])).total_seconds()
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="the clone the make run ran in")
    ap.add_argument("out", type=Path)
    ap.add_argument("--stamps", type=Path, required=True, help="prefix of the .start/.end/.rc/.log/... files")
    a = ap.parse_args()
    s = str(a.stamps)
    out = a.out
    (out / "tables").mkdir(parents=True, exist_ok=True)
    res = a.run / "results"
    summary: dict = {"run": str(a.run)}
    for k in ("commit", "rc", "start", "end"):
        p = Path(f"{s}.{k}")
        summary[k] = p.read_text().strip() if p.is_file() else None
    if summary["start"] and summary["end"]:
        summary["wall_minutes_with_venv"] = round(
            (datetime.fromisoformat(summary["end"]) - datetime.fromisoformat(summary["start"])).total_seconds() / 60, 1)
    log = Path(f"{s}.log").read_text(errors="replace") if Path(f"{s}.log").is_file() else ""
    done = re.findall(r"(\d+) of (\d+) steps \((\d+)%\) done", log)
    summary["jobs_done"] = f"{done[-1][0]} of {done[-1][1]}" if done else None
    stamps = re.findall(r"^\[(\w{3} \w{3} +\d+ \d\d:\d\d:\d\d \d{4})\]", log, flags=re.M)
    if stamps:
        t = [datetime.strptime(x, "%a %b %d %H:%M:%S %Y") for x in stamps]
        summary["snakemake_minutes"] = round((t[-1] - t[0]).total_seconds() / 60, 1)
    if Path(f"{s}.stat_start").is_file() and Path(f"{s}.stat_end").is_file():
        a0, a1 = _stat(Path(f"{s}.stat_start")), _stat(Path(f"{s}.stat_end"))
        d = [y - x for x, y in zip(a0, a1)]
        summary["cpu_share"] = {"user": round(d[0] / sum(d), 3), "system": round(d[2] / sum(d), 3),
                                "idle": round(d[3] / sum(d), 3), "steal": round(d[7] / sum(d), 3)}
    for name in ("strands", "coarse", "runtime"):
        for ext in ("csv", "md"):
            f = res / "tables" / f"{name}.{ext}"
            if f.is_file():
                shutil.copy2(f, out / "tables" / f.name)
    rt = res / "tables" / "runtime.csv"
    if rt.is_file():
        df = pd.read_csv(rt)
        by_rule = df.groupby("rule")["seconds"].agg(["sum", "count"]).sort_values("sum", ascending=False)
        summary["seconds_by_rule"] = {r: {"seconds": round(float(v["sum"]), 1), "jobs": int(v["count"])}
                                      for r, v in by_rule.iterrows()}
        summary["seconds_all_jobs"] = round(float(df["seconds"].sum()), 1)
    st = res / "tables" / "strands.csv"
    if st.is_file():
        df = pd.read_csv(st)
        df = df[(df.d_mm == 3.0) & (df.a_deg == 30.0)]
        summary["F_3_30"] = {f"{r.subject}/{r.method}": round(float(r.fscore), 2) for r in df.itertuples()}
    fine = {}
    for m in sorted(res.glob("*/fine/fine/metrics.json")):
        subj = m.parts[-4]
        d = json.loads(m.read_text())
        lg = a.run / "logs" / "fine" / f"{subj}_fine.log"
        lmax = re.findall(r"L_len's l_max ([0-9.]+) m", lg.read_text()) if lg.is_file() else []
        fine[subj] = {"seconds": d.get("seconds"), "seconds_per_iteration": d["training"].get("seconds_per_iteration"),
                      "final_terms": d["training"].get("final"), "strands": d.get("strands"),
                      "l_max_m": float(lmax[-1]) if lmax else None}
        shutil.copy2(m, out / f"{subj}_fine_metrics.json")
        if lg.is_file():
            shutil.copy2(lg, out / f"{subj}_fine.log")
        c = m.parent / "curves.csv"
        if c.is_file():
            shutil.copy2(c, out / f"{subj}_fine_curves.csv")
    summary["fine"] = fine
    summary["timeline"] = _timeline(log)
    pd.DataFrame(summary["timeline"]).to_csv(out / "timeline.csv", index=False)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    lines = [f"# make run summary ({summary['commit']})", "", "| key | value |", "|---|---|"]
    for k in ("rc", "start", "end", "wall_minutes_with_venv", "snakemake_minutes", "jobs_done", "seconds_all_jobs",
              "cpu_share"):
        lines.append(f"| {k} | {summary.get(k)} |")
    lines += ["", "| rule | jobs | seconds |", "|---|---|---|"]
    for r, v in (summary.get("seconds_by_rule") or {}).items():
        lines.append(f"| {r} | {v['jobs']} | {v['seconds']} |")
    lines += ["", "| subject / method | F 3/30 |", "|---|---|"]
    for k, v in (summary.get("F_3_30") or {}).items():
        lines.append(f"| {k} | {v} |")
    lines += ["", "| subject | fine s | s / it | l_max m | mean length m | max depth in bust m |", "|---|---|---|---|---|---|"]
    for subj, v in fine.items():
        stt = v["strands"] or {}
        lines.append(f"| {subj} | {v['seconds']} | {v['seconds_per_iteration']} | {v['l_max_m']} | "
                     f"{stt.get('mean_length_m', float('nan')):.4f} | {stt.get('max_depth_inside_bust_m', float('nan')):.4f} |")
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
