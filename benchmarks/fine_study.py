"""One Stage II fit of a finished run's subject with config overrides, scored against the ground truth
every ``--eval-every`` steps (issue #16 study: which preview settings make ``fine`` beat its baselines,
and how many iterations it needs).

The fit runs in segments through ``train_fine(stop_after=...)`` and its exact resume, so the scores
at steps 100, 200, ... come from one run and the last one equals a straight run's. At each
evaluation step the strands are decoded and trimmed as the rule ``fine`` exports them, and scored as
the workflow's ``evaluate_strands`` does (100 points a strand, a seeded 10k-strand subset a side).

    .venv/bin/python benchmarks/fine_study.py synth_straight_medium /work/exp/straight_wo1 \
        --set losses.w_orient=1.0 [--method geom] [--results /work/run1/results] [--eval-every 100]

Writes OUT/study.json (one row per evaluation step: F / precision / recall at 2/20, 3/30, 4/40,
strand length, |b . beta| against Stage I's beta, loss terms), OUT/strands.hair (the last step)
and OUT.log.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, parse_sets  # noqa: E402
from fine_diagnosis import abs_cos_beta  # noqa: E402


def beta_alignment(arr: np.ndarray, f_hair, every: int = 20) -> float:
    """Mean |b . beta| of the segment directions of every ``every``-th (N, L, 3) strand."""
    return float(abs_cos_beta(arr[::every], f_hair)[2].mean())


def score_row(strands, gt, subject: str, method: str) -> dict:
    """F / precision / recall at 2/20, 3/30, 4/40 of ``strands`` against ``gt`` (StrandSets), as the
    workflow's ``evaluate_strands`` scores them (100 points a strand, a seeded 10k-strand subset a side)."""
    from hairlib.metrics.config import StrandMetricConfig
    from hairlib.metrics.strands import evaluate_strands

    df = evaluate_strands(strands, gt, subject, method, StrandMetricConfig(max_strands=10000, num_points=100))
    row: dict = {}
    for r in df.itertuples():
        tag = f"{r.d_mm:g}/{r.a_deg:g}"
        row[f"F_{tag}"], row[f"P_{tag}"], row[f"R_{tag}"] = (round(float(r.fscore), 2), round(float(r.precision), 2),
                                                           round(float(r.recall), 2))
    return row


def baseline_row(a, cfg, overrides: dict) -> None:
    """A baseline (prior_sample, field_trace) through the rule's entry function, scored once."""
    from hairlib.io.strands import read_strands
    from hairlib.pipeline.evaluate import find_gt_strands
    from hairlib.pipeline.fine import fine
    from hairlib.stage_config import config_dict

    R = a.results / a.subject
    t0 = time.perf_counter()
    out = fine(R / "scene", R / "coarse", R / "surface", R / "head", a.results / "prior" / "strand_vae.pt",
               a.results / "prior" / "diffusion.pt", a.out / "baseline", method=a.method, cfg=cfg, device="cpu",
               masks_dir=R / "masks", threads=a.threads)
    row = {"step": 0, "fit_seconds": round(time.perf_counter() - t0, 1),
           **score_row(read_strands(Path(out) / "strands.hair"), read_strands(find_gt_strands(R / "scene")),
                       a.subject, a.method)}
    report = {"subject": a.subject, "method": a.method, "overrides": overrides, "results": str(a.results),
              "config": config_dict(cfg), "machine": machine_info(), "rows": [row],
              "command": "python benchmarks/fine_study.py " + " ".join(sys.argv[1:])}
    (a.out / "study.json").write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(row), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("subject")
    ap.add_argument("out", type=Path)
    ap.add_argument("--results", type=Path, default=Path("/work/run1/results"))
    ap.add_argument("--method", default="fine")
    ap.add_argument("--set", dest="sets", action="append", default=[], help="fine config override KEY=VALUE")
    ap.add_argument("--eval-every", type=int, default=100, help="a multiple of fine.checkpoint_every")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--flush-denormal", type=int, choices=(0, 1), default=1,
                    help="torch.set_flush_denormal (1: denormal floats become 0)")
    ap.add_argument("--code-init-dataset", type=Path, default=None,
                    help="strand_dataset.npz: start Z_geom at the mean VAE code of its strands (aligned on the template)")
    ap.add_argument("--stop", type=int, default=None, help="stop after this step (timing checks)")
    a = ap.parse_args()

    from hairlib.coarse.grids import load_grid
    from hairlib.fine.config import BASELINES, PROFILES, method_config
    from hairlib.fine.decode import load_fitted_head
    from hairlib.fine.export import cut_for_export, decode_texture_strands, texel_roots
    from hairlib.fine.trainer import train_fine
    from hairlib.geometry.rays import bounding_sphere
    from hairlib.head import scene_to_metres
    from hairlib.io.scene import load_scene
    from hairlib.io.strands import read_strands, write_strands
    from hairlib.pipeline.common import setup_logging
    from hairlib.pipeline.evaluate import find_gt_strands
    from hairlib.pipeline.fine import build_inputs, orient_weight
    from hairlib.prior.train_diffusion import load_diffusion
    from hairlib.prior.vae import load_strand_vae
    from hairlib.stage_config import config_dict, override

    torch.set_num_threads(a.threads)
    torch.set_flush_denormal(bool(a.flush_denormal))
    a.out.mkdir(parents=True, exist_ok=True)
    setup_logging(str(a.out) + ".log")
    overrides = parse_sets(a.sets)
    if a.method in BASELINES:  # no fit: the rule's own entry builds the strands, scored once
        baseline_row(a, override(PROFILES["preview"], overrides, "fine"), overrides)
        return
    cfg = method_config(override(PROFILES["preview"], overrides, "fine"), a.method)
    # w_orient as the workflow's rule sets it (orient_scale: reliability scales it by Stage I's beta);
    # earlier studies skipped this step (benchmarks/reports/fine_ablation/README.md says which rows)
    cfg, _ = orient_weight(cfg, a.method, a.results / a.subject / "coarse")
    if a.eval_every % cfg.checkpoint_every:
        raise SystemExit(f"--eval-every {a.eval_every} must be a multiple of fine.checkpoint_every {cfg.checkpoint_every}")
    R = a.results / a.subject
    scene = load_scene(R / "scene")
    f = scene_to_metres(R / "head")
    unit = float(bounding_sphere(scene.scale_mat)[1]) * f
    head, verts = load_fitted_head(R / "head")
    f_hair = load_grid(R / "coarse" / "hair_sdf.npz", "cpu")
    f_bust = load_grid(R / "coarse" / "bust_sdf.npz", "cpu")
    vae = load_strand_vae(a.results / "prior" / "strand_vae.pt", "cpu")
    D = load_diffusion(a.results / "prior" / "diffusion.pt", "cpu") if cfg.losses.prior else None
    inputs, decoder = build_inputs(scene, R / "coarse", R / "surface", R / "masks", head, verts, f_hair, vae, cfg,
                                   f, unit, "cpu")
    if a.code_init_dataset is not None:
        from hairlib.prior.alignment import align_strands, scalp_frames
        from hairlib.prior.vae import encode_strands

        with np.load(a.code_init_dataset) as ds:
            local = align_strands(ds["strands"], scalp_frames(head))[0]
        inputs.code_init = torch.as_tensor(encode_strands(vae, local).mean(0))
        overrides["code_init_dataset"] = str(a.code_init_dataset)
    ex_roots = texel_roots(head, verts, cfg.texture_resolution)
    gt = read_strands(find_gt_strands(R / "scene"))
    rows: list[dict] = []
    report = {"subject": a.subject, "method": a.method, "overrides": overrides, "results": str(a.results),
              "config": config_dict(cfg), "machine": machine_info(), "rows": rows,
              "command": "python benchmarks/fine_study.py " + " ".join(sys.argv[1:])}
    fit_s = 0.0
    for stop in range(a.eval_every, cfg.iterations + 1, a.eval_every):
        t0 = time.perf_counter()
        model, summary = train_fine(inputs, decoder, cfg, a.out / "run", D=D, device="cpu",
                                    stop_after=stop if a.stop is None else a.stop)
        fit_s += time.perf_counter() - t0  # evaluation time does not count as fitting time
        if a.stop is not None:
            print(json.dumps({"stop": a.stop, "seconds": round(fit_s, 2), "s_per_it": summary["seconds_per_iteration"]}))
            return
        with torch.no_grad():
            Zg, _ = model.textures()
            arr = decode_texture_strands(Zg, decoder, ex_roots, cfg.export_strands, cfg.seed).cpu().numpy()
        strands, length_info = cut_for_export(arr, f_bust, f_hair, ex_roots.points.cpu().numpy(), cfg)
        row = {"step": stop, "fit_seconds": round(fit_s, 1), "final_terms": summary["final"],
               "strand_length_m": round(float(np.linalg.norm(arr[:, 1:] - arr[:, :-1], axis=-1).sum(1).mean()), 4),
               "abs_cos_beta": round(beta_alignment(arr, f_hair), 3), **length_info,
               **score_row(strands, gt, a.subject, a.method)}
        rows.append(row)
        print(json.dumps(row), flush=True)
        (a.out / "study.json").write_text(json.dumps(report, indent=2) + "\n")
    write_strands(a.out / "strands.hair", strands)


if __name__ == "__main__":
    main()
