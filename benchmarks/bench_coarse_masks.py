"""Stage I under imperfect masks (issue #15): corrupt a synthetic subject's hair masks, run Stage I
on them, and compare the hair masks it renders with the truth.

    .venv/bin/python benchmarks/bench_coarse_masks.py --subject-dir results/<synthetic subject> \
        --profile preview --seed 0 --target-iou 0.7 --out benchmarks/reports/masks

Needs a preprocessed synthetic subject (``make run`` leaves ``results/<id>/{scene,masks,
orientation,head}``; its ``masks`` come from the ``provided`` backend, i.e. the rendered truth)
and Stage I's entry function ``hairlib.pipeline.coarse.coarse`` (issue #13); or ``--analytic``:
the two-sphere subject the Stage I tests use, written to a temporary folder. Steps:

1. ``hairlib.preprocess.mask_corrupt.corrupt_masks_dir``: every view's hair mask corrupted to an
   IoU near ``--target-iou`` (erode/dilate, false blobs, holes), one view losing half its hair;
   person widened by false hair, bust = person minus hair.
2. Stage I (``--profile``'s CoarseConfig, backend grid unless ``--backend``) trained on the
   corrupted masks, in a temporary folder (nothing under results/ is changed).
3. Hair masks of Stage I's meshes (first-hit ray casting, ``hairlib.coarse.evaluate.mask_ious``)
   scored against the *true* masks, on the held-out views and on the training views, beside the
   corrupted inputs' IoU on the same views. Success: the rendered IoU is above the corrupted inputs'.
4. The refined masks the entry function itself wrote (``coarse/masks_refined/hair/NNN.png``,
   ``CoarseConfig.write_refined_masks``; what Stage II reads with ``mask_source: refined``) are
   read back from that folder and scored against the truth too (column "written"); with
   ``refined_mask_stride`` 1 they are the same first-hit masks as step 3, so the two columns agree.

Writes ``coarse_masks_<subject>.{json,md}`` to ``--out``. The orientation maps were computed
with the true masks (rule orientation masks them); only the mask inputs are corrupted.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
from _report import machine_info, write_json  # noqa: E402


def _stage_one():
    """Stage I's entry function, or a clear error when it has not landed."""
    try:
        from hairlib.pipeline.coarse import coarse
    except ImportError as e:
        raise SystemExit(f"bench_coarse_masks: Stage I (hairlib.pipeline.coarse.coarse, issue #13) is not available: {e}")
    return coarse


def main(argv: list[str] | None = None) -> dict:
    import torch

    from hairlib.coarse.evaluate import mask_ious
    from hairlib.io.images import read_mask
    from hairlib.io.meshes import read_mesh
    from hairlib.io.scene import load_scene
    from hairlib.preprocess.mask_corrupt import CorruptConfig, corrupt_masks_dir
    from hairlib.profiles import stage_config

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--subject-dir", type=Path, help="results/<synthetic subject> (scene, masks, orientation, head)")
    src.add_argument("--analytic", type=int, nargs=2, metavar=("VIEWS", "SIZE"),
                     help="instead: the analytic two-sphere subject of tests/_coarse_scene.py (hair sphere over a "
                          "head sphere, exact masks and orientations) with VIEWS ring views of SIZE px")
    ap.add_argument("--iterations", type=int, default=None, help="Stage I iterations override")
    ap.add_argument("--holdout", type=int, nargs="*", default=None, help="Stage I held-out view indices override")
    ap.add_argument("--profile", default="preview", choices=["test", "preview", "paper"])
    ap.add_argument("--backend", default=None, help="Stage I backend override (grid | mlp)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--target-iou", type=float, default=0.7)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--clean-reference", action="store_true",
                    help="also train Stage I on the true masks (its own error at this budget, for comparison)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "masks")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    coarse = _stage_one()
    tmp_subject = None
    if args.analytic:
        sys.path.insert(0, str(ROOT.parent / "tests"))
        import _coarse_scene as cs  # noqa: E402

        tmp_subject = tempfile.TemporaryDirectory(prefix="bench_coarse_masks_subject_")
        sd = cs.write_subject(Path(tmp_subject.name) / "analytic_spheres", n_views=args.analytic[0],
                              size=args.analytic[1])
    else:
        sd = args.subject_dir
    for sub in ("scene", "masks", "orientation", "head"):
        if not (sd / sub).is_dir():
            raise SystemExit(f"{sd / sub}: missing (run the workflow's preprocessing for this synthetic subject first)")
    scene = load_scene(sd / "scene")
    overrides = {"backend": args.backend} if args.backend else {}
    if args.iterations is not None:
        overrides["iterations"] = args.iterations
    if args.holdout is not None:
        overrides["holdout"] = list(args.holdout)
    cfg = stage_config("coarse", args.profile, overrides, "bench_coarse_masks")
    truth = sd / "masks"
    res: dict = {"subject": sd.name, "profile": args.profile, "seed": args.seed, "target_iou": args.target_iou}
    with tempfile.TemporaryDirectory(prefix="bench_coarse_masks_") as td:
        bad = Path(td) / "masks"
        rep = corrupt_masks_dir(truth, bad, CorruptConfig(target_iou=args.target_iou, seed=args.seed))
        t0 = time.perf_counter()
        out = coarse(sd / "scene", bad, sd / "orientation", sd / "head", Path(td) / "coarse", cfg,
                     run_root=Path(td) / "runs")
        res["stage1_wall_s"] = time.perf_counter() - t0
        metrics = json.loads((Path(out) / "metrics.json").read_text())
        hair_mesh, bust_mesh = read_mesh(Path(out) / "hair.ply"), read_mesh(Path(out) / "bust.ply")
        names = list(scene.names)
        written = Path(out) / "masks_refined"
        if cfg.write_refined_masks:
            missing = [n for n in names if not (written / "hair" / f"{n}.png").is_file()]
            if missing or not (written / "summary.json").is_file():
                raise SystemExit(f"bench_coarse_masks: {written}: the entry function wrote no refined hair mask "
                                 f"for view(s) {missing} (or no summary.json)")
            summary = json.loads((written / "summary.json").read_text())
            res["refined_masks"] = {"folder": "coarse/masks_refined (written by hairlib.pipeline.coarse.coarse)",
                                    "views": len(summary["views"]), "stride": summary["stride"],
                                    "cameras": summary["cameras"], "seconds": summary["seconds"],
                                    "hair_iou_vs_input_mean": summary["means"]["all views"].get("hair_iou_vs_input")}
        else:
            written = None
            res["refined_masks"] = None
        if args.clean_reference:
            ref = coarse(sd / "scene", truth, sd / "orientation", sd / "head", Path(td) / "coarse_clean", cfg,
                         run_root=Path(td) / "runs_clean")
            ref_meshes = (read_mesh(Path(ref) / "hair.ply"), read_mesh(Path(ref) / "bust.ply"))
        for split in ("val_views", "train_views"):
            views = [v for v in metrics[split]]
            if not views:
                continue
            idx = [names.index(v) for v in views]
            cams = [scene.cameras[i] for i in idx]
            gt_h = [read_mask(truth / "hair" / f"{v}.png") for v in views]
            gt_b = [read_mask(truth / "bust" / f"{v}.png") for v in views]
            h_iou, b_iou = mask_ious(hair_mesh, bust_mesh, cams, gt_h, gt_b)
            per_view = {}
            for v, cam, mh, mb in zip(views, cams, gt_h, gt_b):
                per_view[v] = {"rendered_hair_iou": mask_ious(hair_mesh, bust_mesh, [cam], [mh], [mb])[0],
                               "corrupted_input_iou": rep["views"][v]["iou"], "corruption": rep["views"][v]["kind"]}
                if written is not None:
                    per_view[v]["written_refined_iou"] = _file_iou(written / "hair" / f"{v}.png", mh)
                if args.clean_reference:
                    per_view[v]["clean_reference_iou"] = mask_ious(*ref_meshes, [cam], [mh], [mb])[0]
            res[split] = {"views": per_view, "rendered_hair_iou_pooled": h_iou, "rendered_bust_iou_pooled": b_iou,
                          "rendered_hair_iou_mean": float(np.mean([p["rendered_hair_iou"] for p in per_view.values()])),
                          "corrupted_input_iou_mean": float(np.mean([p["corrupted_input_iou"] for p in per_view.values()]))}
            if written is not None:
                res[split]["written_refined_iou_mean"] = float(np.mean(
                    [p["written_refined_iou"] for p in per_view.values()]))
        res["corruption"] = {k: rep[k] for k in ("dropped_views", "mean_iou_corrupted", "mean_iou_all")}
        res["stage1_metrics"] = {k: metrics.get(k) for k in ("backend", "steps", "train_seconds", "hair_iou", "bust_iou")}
        for split in ("val_views", "train_views"):
            if args.clean_reference and split in res:
                res[split]["clean_reference_iou_mean"] = float(np.mean(
                    [p["clean_reference_iou"] for p in res[split]["views"].values()]))
    res["machine"] = machine_info(torch=torch.__version__)
    res["config_overrides"] = overrides
    if tmp_subject is not None:
        tmp_subject.cleanup()
    name = f"coarse_masks_{sd.name}"
    write_json(args.out / f"{name}.json", res)
    (args.out / f"{name}.md").write_text(_markdown(res, argv))
    return res


def _written_note(rm: dict | None) -> str:
    """The report's sentence on the refined masks the rule path wrote."""
    if not rm:
        return ("Refined masks: not written by this run (coarse.write_refined_masks false, or a report made "
                "before rule coarse wrote them); column \"written\" not run.")
    return (f"Refined masks: written by rule coarse's entry function (`hairlib.pipeline.coarse.coarse`) to "
            f"`coarse/masks_refined/` for all {rm['views']} views (stride {rm['stride']}, {rm['cameras']}, "
            f"{rm['seconds']:.1f} s), read back from that folder for column \"written\" (the masks Stage II "
            f"reads with `mask_source: refined`); the \"rendered\" columns re-cast the same meshes here.")


def _file_iou(path: Path, truth: np.ndarray) -> float:
    """Hair IoU of a written mask PNG against a true mask (both at 0.5)."""
    from hairlib.io.images import read_mask

    p, t = read_mask(path) >= 0.5, truth >= 0.5
    union = (p | t).sum()
    return float((p & t).sum() / union) if union else float("nan")


def _markdown(r: dict, argv) -> str:
    lines = [f"# Stage I under corrupted hair masks: subject `{r['subject']}`", "",
             f"Command: `.venv/bin/python benchmarks/bench_coarse_masks.py {' '.join(argv or sys.argv[1:])}`; "
             f"Stage I profile `{r['profile']}` ({r['stage1_metrics']['backend']}, {r['stage1_metrics']['steps']} steps, "
             f"{r['stage1_wall_s']:.0f} s wall; machine {r['machine'].get('cpus')} CPUs, load "
             f"{r['machine'].get('load_avg_1min', float('nan')):.1f}).", "",
             f"Corruption: per-view target IoU {r['target_iou']}, mean over corrupted views "
             f"{r['corruption']['mean_iou_corrupted']:.3f}, over all views {r['corruption']['mean_iou_all']:.3f}; "
             f"view(s) {r['corruption']['dropped_views']} lost half the hair.", "",
             _written_note(r.get("refined_masks")), "",
             "| views | corrupted input hair IoU (mean) | Stage I rendered hair IoU vs truth (mean) | pooled | "
             "repaired? | Stage I on the true masks (mean) | written refined masks vs truth (mean) |",
             "|---|---|---|---|---|---|---|"]
    na = lambda d, k: f"{d[k]:.3f}" if k in d else "not run"  # noqa: E731
    for split, label in (("val_views", "held-out"), ("train_views", "training")):
        if split in r:
            s = r[split]
            ok = "yes" if s["rendered_hair_iou_mean"] > s["corrupted_input_iou_mean"] else "NO"
            lines.append(f"| {label} ({len(s['views'])}) | {s['corrupted_input_iou_mean']:.3f} | "
                         f"{s['rendered_hair_iou_mean']:.3f} | {s['rendered_hair_iou_pooled']:.3f} | {ok} | "
                         f"{na(s, 'clean_reference_iou_mean')} | {na(s, 'written_refined_iou_mean')} |")
    lines += ["", "| view | split | corruption | input IoU | rendered IoU | on true masks | written refined mask |",
              "|---|---|---|---|---|---|---|"]
    for split in ("val_views", "train_views"):
        for v, p in (r.get(split) or {}).get("views", {}).items():
            lines.append(f"| {v} | {split[:-6]} | {p['corruption']} | {p['corrupted_input_iou']:.3f} | "
                         f"{p['rendered_hair_iou']:.3f} | {na(p, 'clean_reference_iou')} | "
                         f"{na(p, 'written_refined_iou')} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
