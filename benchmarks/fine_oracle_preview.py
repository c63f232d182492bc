"""Stage II on the oracle (issue #16): for each subject folder (scene/, head/, masks/ as the workflow
writes them), build the oracle coarse outputs and visible surface if missing, run the given methods
through the rule's entry function and score them against the ground truth with the strand metrics;
write one CSV of every metric and a Markdown table (precision / recall / F at 2/20, 3/30, 4/40 and
seconds per method).

    .venv/bin/python benchmarks/fine_oracle_preview.py --subjects /tmp/fp/results/synth_straight_medium \
        /tmp/fp/results/synth_curly_short --vae results/prior/strand_vae.pt \
        --diffusion results/prior/diffusion.pt --methods field_trace,prior_sample,geom,fine_no_prior,fine \
        --profile preview --out benchmarks/reports/fine_oracle_preview
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--subjects", nargs="+", type=Path, required=True)
    ap.add_argument("--vae", required=True)
    ap.add_argument("--diffusion")
    ap.add_argument("--methods", default="field_trace,prior_sample,geom,fine_no_prior,fine")
    ap.add_argument("--profile", default="preview")
    ap.add_argument("--overrides", default="{}", help="JSON FineConfig overrides (e.g. fewer iterations)")
    ap.add_argument("--max-strands", type=int, default=10000, help="evaluation strands per side")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True, help="output stem (.csv, .json, .md)")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    import logging

    import pandas as pd

    from hairlib.coarse.oracle import PROFILES as ORACLE, build_oracle, write_visible_surface
    from hairlib.pipeline.evaluate import evaluate
    from hairlib.pipeline.fine import fine
    from hairlib.profiles import stage_config

    logging.basicConfig(level=logging.INFO)
    cfg = stage_config("fine", a.profile, json.loads(a.overrides))
    rows, runs = [], {}
    for subj in a.subjects:
        if not (subj / "coarse" / "hair_sdf.npz").is_file():
            build_oracle(subj / "scene", subj / "head", subj / "coarse", ORACLE[a.profile])
        if not (subj / "surface" / "points.npz").is_file():
            write_visible_surface(subj / "scene", subj / "coarse", subj / "head", subj / "surface")
        for m in a.methods.split(","):
            out = subj / "fine" / m
            t0 = time.perf_counter()
            fine(subj / "scene", subj / "coarse", subj / "surface", subj / "head", a.vae, a.diffusion, out, method=m,
                 cfg=cfg, profile=a.profile, device="cpu", masks_dir=subj / "masks")
            secs = time.perf_counter() - t0
            met = json.loads((out / "metrics.json").read_text())
            df = evaluate(out / "strands.hair", subj / "scene", subj.name, m, subj / "eval" / f"{m}.csv",
                          settings={"max_strands": a.max_strands})
            df["seconds"] = round(secs, 1)
            rows.append(df)
            runs[f"{subj.name}/{m}"] = {"seconds": round(secs, 1), "strands": met["strands"],
                                        "training": met.get("training", {})}
    table = pd.concat(rows, ignore_index=True)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(a.out.with_suffix(".csv"), index=False, float_format="%.4f")
    write_json(a.out.with_suffix(".json"), {"machine": machine_info(torch=torch.__version__, threads=a.threads),
                                            "profile": a.profile, "overrides": json.loads(a.overrides),
                                            "vae": a.vae, "diffusion": a.diffusion, "runs": runs})
    print(table.to_string(index=False))


if __name__ == "__main__":
    main()
