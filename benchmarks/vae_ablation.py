"""The paper's curvature ablation of the strand VAE: train with and without lambda_c, compare.

    python benchmarks/vae_ablation.py --dataset results/prior/strand_dataset.npz \
        --out benchmarks/vae_ablation --profile preview [--jobs 2] [--seed 0] [--report benchmarks/reports/vae_ablation.md]

Trains ``train_strand_vae`` twice on the same dataset, seed and profile -- lambda_c = 1 (the
paper's data term) and lambda_c = 0 -- in separate processes (``--jobs 2`` runs them side by
side, one torch thread each), then writes one Markdown table of the held-out errors per style
(mean and 95th-percentile point error in mm, orientation error in degrees, curvature error),
the training wall / CPU times and the machine's load. Nothing is hard-coded: every figure is
read from the two runs' ``reports/vae_eval.csv`` and ``strand_vae.pt``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

_CHILD = """
import json, sys, time, logging, torch
logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
torch.set_num_threads(int(sys.argv[5]))
from hairlib.prior.train_vae import train_strand_vae
t, c = time.perf_counter(), time.process_time()
train_strand_vae(sys.argv[1], sys.argv[2], profile=sys.argv[3], device="cpu", seed=int(sys.argv[6]), resume=True,
                 with_curvature=sys.argv[4] == "1")
json.dump({"wall_s": time.perf_counter() - t, "cpu_s": time.process_time() - c}, open(sys.argv[2] + "/timing.json", "w"))
"""


def main(argv: list[str] | None = None) -> Path:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", type=Path, required=True, help="strand_dataset.npz (rule strand_dataset)")
    ap.add_argument("--out", type=Path, required=True, help="folder for the two training runs")
    ap.add_argument("--profile", default="preview", choices=["test", "preview", "paper"])
    ap.add_argument("--jobs", type=int, default=2, choices=[1, 2])
    ap.add_argument("--seed", type=int, default=0, help="seed of both runs (initialisation, batches, noise)")
    ap.add_argument("--report", type=Path, default=Path("benchmarks/reports/vae_ablation.md"))
    args = ap.parse_args(argv)
    if not args.dataset.is_file():
        raise SystemExit(f"{args.dataset}: no such strand dataset (run: snakemake results/prior/strand_dataset.npz)")
    runs = {"with curvature (lambda_c = 1)": ("with_curv", "1"), "without curvature (lambda_c = 0)": ("no_curv", "0")}
    threads = "1" if args.jobs == 2 else "2"
    procs, load0 = [], os.getloadavg()[0]
    for name, (sub, flag) in runs.items():
        d = args.out / sub
        d.mkdir(parents=True, exist_ok=True)
        cmd = [sys.executable, "-c", _CHILD, str(args.dataset), str(d), args.profile, flag, threads, str(args.seed)]
        log = open(d / "train.log", "w")
        p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        procs.append((name, d, p))
        if args.jobs == 1:
            p.wait()
    for name, d, p in procs:
        if p.wait() != 0:
            raise SystemExit(f"{name}: training failed, see {d / 'train.log'}")
    load1 = os.getloadavg()[0]
    lines = [f"# Strand VAE curvature ablation ({args.profile} profile)", "",
             f"Dataset `{args.dataset}`; seed {args.seed}; held-out hairstyles never trained on; z = z_mu. Two runs "
             f"{'side by side, one torch thread each' if args.jobs == 2 else 'one after the other, two threads'}; "
             f"machine: {os.cpu_count()} CPUs, {platform.platform()}; 1-min load {load0:.1f} at start, {load1:.1f} at end.", ""]
    frames = []
    for name, d, _ in procs:
        df = pd.read_csv(d / "reports" / "vae_eval.csv")
        df.insert(0, "run", name)
        frames.append(df)
        t = json.loads((d / "timing.json").read_text())
        lines.append(f"* {name}: train wall {t['wall_s']:.0f} s, CPU {t['cpu_s']:.0f} s")
    table = pd.concat(frames)
    cols = list(table.columns)
    lines += ["", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in table.itertuples(index=False):
        lines.append("| " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in row) + " |")
    cw = table[(table["style"] == "curly")].set_index("run")["curv_err"]
    names = list(runs)
    lines += ["", f"Curly curvature error: {cw[names[0]]:.4g} with the term, {cw[names[1]]:.4g} without "
              f"({'lower' if cw[names[0]] < cw[names[1]] else 'NOT lower'} with the curvature term)."]
    args.report.parent.mkdir(parents=True, exist_ok=True)
    args.report.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return args.report


if __name__ == "__main__":
    main()
