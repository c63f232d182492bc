"""Accuracy of Gabor orientation maps on rendered synthetic subjects, per hairstyle.

    python benchmarks/bench_orientation_synthetic.py --size 256 --views 4 --spp 64 --json results/bench_orient_synth.json

Issue #3 target: median undirected error against the ground-truth projected strand directions
on hair pixels under 10 deg. For each style (straight, wavy, curly; medium length, left
parting, 10k strands) a subject is generated and rendered (``hairlib.synth``), every view's
orientation map is computed with the paper's settings (``OrientationConfig()``) on the
rendered RGB with the rendered hair mask, and compared with
``strand_orientation_gt`` (visible GT segments rasterised per pixel, doubled-angle mean).
Reported per style, over all views' pixels: the median error on all hair pixels (mask >= 0.5)
that have a GT direction, on the top-50% confidence half of them (the Stage I loss is
confidence-weighted), on the coherent-GT pixels (coherence > 0.9: no crossing strands in the
pixel), the fraction of hair pixels with GT, and a control (GT rotated by 90 deg, must be far
worse). Also reported: the median error of the GT itself smoothed by a Gaussian of sigma 2 px
(in doubled angles), a floor for any estimator that averages over a Gabor-sized window.
Wall and CPU seconds are given; on a shared machine wall time depends on the others' load.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from hairlib.io.images import read_image, read_mask
from hairlib.io.scene import load_scene
from hairlib.io.strands import read_strands
from hairlib.preprocess.orientation import (
    OrientationConfig, orientation_map, strand_orientation_gt, undirected_angle_error,
)
from hairlib.synth.render import MELANIN_JITTER, RGB_SAMPLERS, render_views
from hairlib.synth.subject import SyntheticSubjectConfig, build_subject, write_subject

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402

STYLES = ("straight", "wavy", "curly")


def smoothed_gt_error(gt: np.ndarray, sel: np.ndarray, sigma: float = 2.0) -> np.ndarray:
    """Errors (deg) on ``sel`` of the GT angle map smoothed in doubled angles by a Gaussian of ``sigma`` px."""
    ok = np.isfinite(gt)
    c = np.where(ok, np.cos(2 * gt), 0.0).astype(np.float32)
    s = np.where(ok, np.sin(2 * gt), 0.0).astype(np.float32)
    cs, ss = cv2.GaussianBlur(c, (0, 0), sigma), cv2.GaussianBlur(s, (0, 0), sigma)
    smooth = np.mod(0.5 * np.arctan2(ss, cs), math.pi)
    return np.degrees(undirected_angle_error(smooth[sel], gt[sel]))


def evaluate_subject(root: Path, cfg: OrientationConfig | None = None) -> dict:
    """Orientation error figures of one written subject (see the module docstring)."""
    scene = load_scene(root)
    strands = read_strands(scene.gt_strands)
    acc: dict[str, list[np.ndarray]] = {k: [] for k in ("all", "top50", "coherent", "rotated", "gt_smoothed")}
    per_view, hair_px, gt_px = [], 0, 0
    for i, name in enumerate(scene.names):
        mask = read_mask(scene.hair_mask_paths[i])
        om = orientation_map(read_image(scene.image_paths[i]), cfg, mask=mask)
        depth = np.load(root / "gt" / "depth" / f"{name}.npz")["depth"]
        gt, coh, _ = strand_orientation_gt(strands.points, strands.counts, scene.cameras[i], depth)
        hair = mask >= 0.5
        sel = hair & np.isfinite(gt)
        hair_px += int(hair.sum())
        gt_px += int(sel.sum())
        if not sel.any():
            continue
        err = np.degrees(undirected_angle_error(om.angle[sel], gt[sel]))
        conf = om.confidence[sel]
        top = conf >= np.median(conf)
        acc["all"].append(err)
        acc["top50"].append(err[top])
        acc["coherent"].append(err[coh[sel] > 0.9])
        acc["rotated"].append(np.degrees(undirected_angle_error(om.angle[sel], gt[sel] + math.pi / 2)))
        acc["gt_smoothed"].append(smoothed_gt_error(gt, sel))
        per_view.append({"view": name, "pixels": int(sel.sum()), "median_deg": float(np.median(err)),
                         "median_top50_deg": float(np.median(err[top]))})
    med = {f"median_{k}_deg": float(np.median(np.concatenate(v))) if v else float("nan") for k, v in acc.items()}
    return {**med, "hair_pixels": hair_px, "gt_pixels": gt_px,
            "gt_fraction_of_hair": gt_px / max(hair_px, 1), "per_view": per_view}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=256, help="image width = height, pixels")
    ap.add_argument("--views", type=int, default=4)
    ap.add_argument("--spp", type=int, default=64, help="samples per pixel of the RGB pass")
    ap.add_argument("--styles", nargs="+", default=list(STYLES), choices=STYLES)
    ap.add_argument("--length", default="medium", choices=["short", "medium", "long"])
    ap.add_argument("--strands", type=int, default=10000)
    ap.add_argument("--melanin-jitter", type=float, default=MELANIN_JITTER)
    ap.add_argument("--sampler", default="multijitter", choices=RGB_SAMPLERS)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None, help="write the figures and machine info here")
    args = ap.parse_args(argv)
    if args.size < 64 or args.views < 1 or args.spp < 1:
        ap.error("--size must be >= 64, --views and --spp >= 1")

    res: dict = {"size": args.size, "views": args.views, "spp": args.spp, "length": args.length,
                 "strands": args.strands, "melanin_jitter": args.melanin_jitter, "sampler": args.sampler,
                 "seed": args.seed, "target_median_deg": 10.0, "styles": {}}
    for style in args.styles:
        cfg = SyntheticSubjectConfig(style=style, length=args.length, parting="left", num_strands=args.strands,
                                     num_views=args.views, width=args.size, height=args.size, spp=args.spp,
                                     seed=args.seed, melanin_jitter=args.melanin_jitter)
        with tempfile.TemporaryDirectory(prefix="bench_orient_synth_") as tmp:
            w0, c0 = time.perf_counter(), time.process_time()
            geom = build_subject(cfg)
            views = render_views(geom.vertices, geom.head.f, geom.strands, geom.cameras, spp=cfg.spp,
                                 hair_color=cfg.hair_color, seed=cfg.seed, melanin_jitter=cfg.melanin_jitter,
                                 sampler=args.sampler)
            root = write_subject(Path(tmp) / style, cfg, geom, views)
            w1, c1 = time.perf_counter(), time.process_time()
            r = evaluate_subject(root)
            w2, c2 = time.perf_counter(), time.process_time()
        r.update({"seconds_subject_wall": w1 - w0, "seconds_subject_cpu": c1 - c0,
                  "seconds_eval_wall": w2 - w1, "seconds_eval_cpu": c2 - c1})
        res["styles"][style] = r
        print(f"{style:8s} {args.size} px, {args.views} views, spp {args.spp}: median {r['median_all_deg']:.1f} deg "
              f"(top-50% confidence {r['median_top50_deg']:.1f}, coherent GT {r['median_coherent_deg']:.1f}, "
              f"GT smoothed 2 px {r['median_gt_smoothed_deg']:.1f}, rotated {r['median_rotated_deg']:.1f}); "
              f"GT on {100 * r['gt_fraction_of_hair']:.0f}% of {r['hair_pixels']} hair px; "
              f"subject {w1 - w0:.0f} s wall / {c1 - c0:.0f} s CPU", flush=True)
    res["machine"] = machine_info()
    return write_json(args.json, res)


if __name__ == "__main__":
    main()
