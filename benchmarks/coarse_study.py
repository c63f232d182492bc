"""One Stage I run of a finished run's subject with config overrides, scored against the ground truth
(issue #13 study: which preview settings reach the Stage I targets).

Trains ``coarse`` (the preview profile plus ``--set`` overrides), extracts the visible surface with
the subject's own surface config, and scores both with the workflow's ``coarse_metrics``. The
subject's preprocessing (scene/, masks/, orientation/, head/) comes from ``--results``.

    .venv/bin/python benchmarks/coarse_study.py synth_curly_short /work/exp/coarse/curly_base \
        [--set feature_res=64] [--results /work/run2/results] [--threads 1]

Writes OUT/study.json (overrides, the metrics row, the one-way Chamfer terms, train seconds, the
volume-rendered held-out IoU, the export clean-up counts), OUT/{coarse,surface,eval}/ and OUT.log.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, parse_sets  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("subject")
    ap.add_argument("out", type=Path)
    ap.add_argument("--set", dest="sets", action="append", default=[], help="coarse config override KEY=VALUE")
    ap.add_argument("--results", type=Path, default=Path("/work/run2/results"))
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()

    from hairlib.coarse.config import PROFILES
    from hairlib.pipeline.coarse import coarse
    from hairlib.pipeline.common import setup_logging
    from hairlib.pipeline.surface import coarse_metrics, visible_surface
    from hairlib.stage_config import config_dict, override

    a.out.mkdir(parents=True, exist_ok=True)
    setup_logging(str(a.out) + ".log")
    overrides = parse_sets(a.sets)
    cfg = override(PROFILES["preview"], overrides, "coarse")
    R = a.results / a.subject
    t0 = time.perf_counter()
    coarse(R / "scene", R / "masks", R / "orientation", R / "head", a.out / "coarse", cfg, run_root=a.out / "runs",
           threads=a.threads)
    t1 = time.perf_counter()
    surface_cfg = json.loads((R / "surface" / "config.json").read_text())
    visible_surface(a.out / "coarse", R / "scene", R / "head", a.out / "surface", surface_cfg)
    t2 = time.perf_counter()
    coarse_metrics(a.out / "coarse", a.out / "surface", R / "scene", R / "orientation", a.out / "eval" / "metrics.json",
                   a.subject)
    cm = json.loads((a.out / "coarse" / "metrics.json").read_text())
    details = json.loads((a.out / "eval" / "metrics_details.json").read_text())
    report = {"subject": a.subject, "overrides": overrides, "results": str(a.results), "config": config_dict(cfg),
              "metrics": json.loads((a.out / "eval" / "metrics.json").read_text()),
              "chamfer_terms_mm": {k: details[k] for k in ("gt_to_pred_mm", "pred_to_gt_mm") if k in details},
              "volume_rendered_iou": {k: cm["validation"][k] for k in ("hair_iou", "bust_iou", "hair_iou_in_bounds",
                                                                        "bust_iou_in_bounds")},
              "cleanup": cm.get("cleanup"), "train_seconds": cm["train_seconds"],
              "seconds": {"coarse": round(t1 - t0, 1), "surface": round(t2 - t1, 1),
                          "metrics": round(time.perf_counter() - t2, 1)},
              "machine": machine_info(), "command": "python benchmarks/coarse_study.py " + " ".join(sys.argv[1:])}
    (a.out / "study.json").write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps({"metrics": report["metrics"], "chamfer": report["chamfer_terms_mm"],
                      "seconds": report["seconds"]}))


if __name__ == "__main__":
    main()
