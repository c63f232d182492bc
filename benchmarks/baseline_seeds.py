"""The two floors of issue #16's table (``prior_sample``, ``field_trace``) at other seeds, on a finished run.

    .venv/bin/python benchmarks/baseline_seeds.py /work/run8/results OUT_DIR --seeds 1 2 [--threads 1]

``prior_sample`` is ONE unconditioned draw of the diffusion prior, so its score depends on which
hairstyle that draw happens to be; ``field_trace``'s seed picks its roots. Each (subject, method, seed)
is built by the rule's own function (``hairlib.pipeline.fine.fine``, the preview profile with
``seed`` overridden) from the run's results, and scored by the rule's own ``evaluate`` with the run's
metric settings (``eval/<method>.config.json``). Writes ``OUT_DIR/<subject>_<method>_seed<N>.csv``
(the rule's tidy table) and ``OUT_DIR/baseline_seeds.json`` (F at every threshold, the command, the machine).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info  # noqa: E402

METHODS = ("prior_sample", "field_trace")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", type=Path, help="a finished run's results/")
    ap.add_argument("out", type=Path)
    ap.add_argument("--seeds", type=int, nargs="+", required=True)
    ap.add_argument("--subjects", nargs="+", default=["synth_straight_medium", "synth_curly_short"])
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()

    from hairlib.pipeline.evaluate import evaluate
    from hairlib.pipeline.fine import fine
    from hairlib.profiles import stage_config

    R = a.results
    a.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for sub in a.subjects:
        S = R / sub
        for method in METHODS:
            settings_file = S / "eval" / f"{method}.config.json"
            if not settings_file.is_file():
                raise ValueError(f"{settings_file}: missing (the run's metric settings for {method})")
            settings = {k: v for k, v in json.loads(settings_file.read_text()).items() if k != "__config__"}
            for seed in a.seeds:
                cfg = stage_config("fine", "preview", {"seed": seed}, key=f"subjects[{sub}].fine")
                with tempfile.TemporaryDirectory(dir=a.out) as tmp:
                    out_dir = Path(tmp) / method
                    fine(S / "scene", S / "coarse", S / "surface", S / "head", R / "prior" / "strand_vae.pt",
                         R / "prior" / "diffusion.pt", out_dir, method=method, cfg=cfg, profile="preview",
                         device="cpu", masks_dir=S / "masks", threads=a.threads)
                    csv = a.out / f"{sub}_{method}_seed{seed}.csv"
                    df = evaluate(out_dir / "strands.hair", S / "scene", sub, method, csv, settings, threads=a.threads)
                f = {f"{r['d_mm']:g}/{r['a_deg']:g}": round(float(r["fscore"]), 2) for r in df.to_dict("records")}
                rows.append({"subject": sub, "method": method, "seed": seed, "csv": csv.name, "F": f})
                print(json.dumps(rows[-1]), flush=True)
    out = {"results": str(R), "rows": rows, "machine": machine_info(),
           "command": "python benchmarks/baseline_seeds.py " + " ".join(sys.argv[1:])}
    (a.out / "baseline_seeds.json").write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
