"""Head-fit accuracy on synthetic subjects: mean vertex error of the fitted head against the truth.

    python benchmarks/bench_head_fit.py --seeds 0 1 2 --noise-px 2 --json benchmarks/reports/head_fit_synthetic.json

Each seed generates a synthetic subject (8 views at 160 px, random head shape with shape_std 1,
``hairlib.synth.subject``), projects its true 68 landmarks with ``--noise-px`` Gaussian pixel noise
(``hairlib.preprocess.landmarks.synthetic_landmarks``) and fits the template head to them
(``hairlib.head.fit.fit_head`` on the CPU). Errors are in millimetres: the mean distance of the
fitted to the true vertices over the head region (template y > -0.12 m, FLAME's head without the
neck and torso) and over the scalp vertices. Target (issue #3): < 3 mm each.
tests/test_head_fit.py checks the same quantity on seed 0.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402

HEAD_Y = -0.12  # model-frame height below which the template is neck/torso


def fit_one(seed: int, noise_px: float, root: Path) -> dict:
    from hairlib.head.fit import fit_head
    from hairlib.head.template import template_head
    from hairlib.io.scene import load_scene
    from hairlib.preprocess.landmarks import synthetic_landmarks
    from hairlib.synth.subject import SyntheticSubjectConfig, generate_subject

    cfg = SyntheticSubjectConfig(style="straight", length="short", parting="none", num_strands=1000, num_views=8,
                                 width=160, height=160, spp=2, seed=seed, shape_std=1.0)
    generate_subject(root, cfg)
    scene = load_scene(root)
    lmk = synthetic_landmarks(scene, noise_px=noise_px, seed=seed)
    gt = np.load(root / "gt" / "head.npz")
    head = template_head()
    t0 = time.perf_counter()
    fit = fit_head(scene, lmk, head, device="cpu")
    wall = time.perf_counter() - t0
    err = np.linalg.norm(fit.vertices - gt["vertices"], axis=1)
    return {"seed": seed, "head_mm": round(1e3 * float(err[head.v_template[:, 1] > HEAD_Y].mean()), 3),
            "scalp_mm": round(1e3 * float(err[np.unique(head.f[head.scalp_faces])].mean()), 3),
            "bust_mm": round(1e3 * float(err.mean()), 3), "scale": round(float(fit.scale), 5),
            "views_used": len(fit.views_used), "fit_wall_s": round(wall, 2)}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--noise-px", type=float, default=2.0)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    rows = []
    for seed in args.seeds:
        with tempfile.TemporaryDirectory() as d:
            rows.append(fit_one(seed, args.noise_px, Path(d) / "subject"))
        print(rows[-1])
    report = {"benchmark": "head fit on synthetic subjects", "command": "python benchmarks/bench_head_fit.py "
              + " ".join(argv if argv is not None else sys.argv[1:]), "noise_px": args.noise_px, "target_mm": 3.0,
              "runs": rows, "head_mm_max": max(r["head_mm"] for r in rows),
              "scalp_mm_max": max(r["scalp_mm"] for r in rows), "machine": machine_info(torch=torch.__version__)}
    return write_json(args.json, report)


if __name__ == "__main__":
    main()
