"""The connected-component clean-up (hairlib.coarse.cleanup.keep_components) applied to a finished run's
Stage I grids, re-scored with the workflow's visible_surface + coarse_metrics: what the clean-up alone
changes, training untouched (the domain restriction needs the training data and is not applied here).

    .venv/bin/python benchmarks/coarse_cleanup_offline.py /work/run2/results/synth_curly_short \
        /work/exp/cc/curly [--hair-fraction 0.01] [--bust-fraction 1.0]

``--hair-offset-mm d`` also moves f_hair's surface out by d (f - d) after the clean-up: the trade-off
between coverage (GT strand points inside f_hair or within 2 mm of it) and the surface figures.
``--skip-components`` leaves the components alone (to score an offset on grids already cleaned).
``--bust-extent-head`` grows f_bust to the fitted head mesh's box afterwards, as ``coarse.bust_extent: head``
does at export (hairlib.coarse.export.extend_bust_to_head), and rewrites bust.ply.

Writes OUT/{coarse,surface,eval}/ and OUT/study.json (the before / after metrics rows).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("subject_dir", type=Path, help="results/<subject> of a finished run")
    ap.add_argument("out", type=Path)
    ap.add_argument("--hair-fraction", type=float, default=0.01)
    ap.add_argument("--bust-fraction", type=float, default=1.0)
    ap.add_argument("--hair-offset-mm", type=float, default=0.0)
    ap.add_argument("--skip-components", action="store_true")
    ap.add_argument("--bust-extent-head", action="store_true")
    ap.add_argument("--before", type=Path, default=None,
                    help="metrics.json to report as 'before' (default: SUBJECT_DIR/eval/coarse/metrics.json)")
    a = ap.parse_args()

    from hairlib.coarse.cleanup import keep_components
    from hairlib.pipeline.surface import coarse_metrics, visible_surface

    R = a.subject_dir
    subject = R.name
    if a.out.exists():
        shutil.rmtree(a.out)
    shutil.copytree(R / "coarse", a.out / "coarse", symlinks=False)
    counts = {}
    for name, frac in (("hair", a.hair_fraction), ("bust", a.bust_fraction)):
        f = a.out / "coarse" / f"{name}_sdf.npz"
        z = dict(np.load(f))
        h = float((z["bbox_max"] - z["bbox_min"]).max() / (z["sdf"].shape[0] - 1))
        if not a.skip_components:
            z["sdf"], counts[name] = keep_components(z["sdf"], frac, h)
        if name == "hair" and a.hair_offset_mm:
            z["sdf"] = (z["sdf"] - a.hair_offset_mm * 1e-3).astype(np.float32)
        if name == "bust" and a.bust_extent_head:
            from hairlib.coarse.export import extend_bust_to_head, marching_cubes_mesh
            from hairlib.head import scene_to_metres
            from hairlib.io.meshes import read_mesh

            head = read_mesh(R / "head" / "head.obj")
            head.vertices = np.asarray(head.vertices) * scene_to_metres(R / "head")
            z["sdf"], z["bbox_min"], z["bbox_max"], counts["bust_extent"] = extend_bust_to_head(
                z["sdf"], z["bbox_min"], z["bbox_max"], head)
            z["sdf"], counts["bust_extent"]["components"] = keep_components(z["sdf"], frac, h)
            marching_cubes_mesh(z["sdf"], z["bbox_min"], z["bbox_max"]).export(a.out / "coarse" / "bust.ply")
        np.savez_compressed(f, **z)
    visible_surface(a.out / "coarse", R / "scene", R / "head", a.out / "surface",
                    json.loads((R / "surface" / "config.json").read_text()))
    coarse_metrics(a.out / "coarse", a.out / "surface", R / "scene", R / "orientation", a.out / "eval" / "metrics.json",
                   subject)
    details = json.loads((a.out / "eval" / "metrics_details.json").read_text())
    report = {"subject": subject, "source": str(R), "components": counts,
              "hair_offset_mm": a.hair_offset_mm,
              "before": json.loads((a.before or R / "eval" / "coarse" / "metrics.json").read_text()),
              "after": json.loads((a.out / "eval" / "metrics.json").read_text()),
              "chamfer_terms_mm_after": {k: details[k] for k in ("gt_to_pred_mm", "pred_to_gt_mm")},
              "machine": machine_info(), "command": "python benchmarks/coarse_cleanup_offline.py " + " ".join(sys.argv[1:])}
    (a.out / "study.json").write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps({"before": report["before"], "after": report["after"]}))


if __name__ == "__main__":
    main()
