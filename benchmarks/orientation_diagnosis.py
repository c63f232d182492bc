"""Why Gabor orientation maps miss 10 deg on wavy / curly synthetic subjects: a diagnosis.

    python benchmarks/orientation_diagnosis.py --size 256 --views 2 --spp 64 \
        --json benchmarks/reports/orientation_diagnosis_256.json

For each style the subject of ``bench_orientation_synthetic.py`` (medium length, left parting,
10k strands, seed 0) is rendered, and the paper's Gabor map (``OrientationConfig()``) is compared
with the projected GT strand directions on hair pixels for three images of the same strands:

* ``render``: the Mitsuba render (what the issue's figure uses);
* ``drawing``: a noise-free line drawing of the visible strands (painter's algorithm from far
  to near, ``--line-px`` wide anti-aliased lines, a random grey per strand, drawn at
  ``--supersample`` x the size and area-averaged down): no shading, no Monte-Carlo noise, so
  what is left is the estimator on this geometry;
* and two properties of the GT itself: the median angle between the GT of 4-adjacent hair
  pixels (how much visible strands cross at pixel scale), and the error of the GT smoothed by
  a Gaussian of 2 px in doubled angles (a floor for any windowed estimator).

Every figure is computed here; nothing is hard-coded.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from hairlib.preprocess.orientation import orientation_map, strand_orientation_gt, undirected_angle_error
from hairlib.synth.render import render_views
from hairlib.synth.subject import SyntheticSubjectConfig, build_subject

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402
from bench_orientation_synthetic import STYLES, smoothed_gt_error  # noqa: E402


def line_drawing(points: np.ndarray, counts: np.ndarray, camera, depth: np.ndarray, *, line_px: float = 0.6,
                 supersample: int = 4, seed: int = 1) -> np.ndarray:
    """(H, W) float32 grey drawing in [0, 1] of the strand segments visible to ``camera``.

    Segments whose midpoint lies within 1 cm of ``depth`` (the front surface, metres) are drawn
    far to near, each strand in its own random grey in [0.3, 1]."""
    rng = np.random.default_rng(seed)
    cnt = np.asarray(counts, np.int64)
    sid = np.repeat(np.arange(len(cnt)), cnt)
    grey = rng.uniform(0.3, 1.0, len(cnt))
    ok = np.ones(len(points) - 1, bool)
    ok[np.cumsum(cnt)[:-1] - 1] = False
    (u0, z0), (u1, z1) = camera.project(points[:-1][ok]), camera.project(points[1:][ok])
    zm, um = 0.5 * (z0 + z1), 0.5 * (u0 + u1)
    H, W = depth.shape
    col = np.clip(np.rint(um[:, 0]).astype(int), 0, W - 1)
    row = np.clip(np.rint(um[:, 1]).astype(int), 0, H - 1)
    front = depth[row, col]
    vis = np.flatnonzero((z0 > 0) & (z1 > 0) & (zm < np.where(np.isfinite(front), front, np.inf) + 0.01))
    order = vis[np.argsort(-zm[vis])]
    S = int(supersample)
    img = np.zeros((H * S, W * S), np.float32)
    a0 = np.rint(((u0[order] + 0.5) * S - 0.5) * 16).astype(np.int64)
    a1 = np.rint(((u1[order] + 0.5) * S - 0.5) * 16).astype(np.int64)
    gs = grey[sid[:-1][ok][order]]
    th = max(1, int(round(line_px * S)))
    for q in range(len(order)):
        cv2.line(img, (int(a0[q, 0]), int(a0[q, 1])), (int(a1[q, 0]), int(a1[q, 1])), float(gs[q]), th,
                 cv2.LINE_AA, shift=4)
    return cv2.resize(img, (W, H), interpolation=cv2.INTER_AREA) if S > 1 else img


def adjacent_gt_difference(gt: np.ndarray, sel: np.ndarray) -> np.ndarray:
    """Undirected angles (deg) between the GT of horizontally and vertically adjacent selected pixels."""
    out = []
    for a, b, ma, mb in ((gt[:, :-1], gt[:, 1:], sel[:, :-1], sel[:, 1:]), (gt[:-1], gt[1:], sel[:-1], sel[1:])):
        k = ma & mb
        out.append(np.degrees(undirected_angle_error(a[k], b[k])))
    return np.concatenate(out)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--views", type=int, default=2)
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--styles", nargs="+", default=list(STYLES), choices=STYLES)
    ap.add_argument("--strands", type=int, default=10000)
    ap.add_argument("--line-px", type=float, default=0.6)
    ap.add_argument("--supersample", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    res: dict = {k: getattr(args, k) for k in ("size", "views", "spp", "strands", "line_px", "supersample", "seed")}
    res["styles"] = {}
    for style in args.styles:
        c0 = time.process_time()
        cfg = SyntheticSubjectConfig(style=style, length="medium", parting="left", num_strands=args.strands,
                                     num_views=args.views, width=args.size, height=args.size, spp=args.spp,
                                     seed=args.seed)
        geom = build_subject(cfg)
        views = render_views(geom.vertices, geom.head.f, geom.strands, geom.cameras, spp=cfg.spp,
                             hair_color=cfg.hair_color, seed=cfg.seed, melanin_jitter=cfg.melanin_jitter)
        acc: dict[str, list[np.ndarray]] = {"render": [], "drawing": [], "adjacent_gt": [], "gt_smoothed": []}
        for cam, view in zip(geom.cameras, views):
            gt = strand_orientation_gt(geom.strands.points, geom.strands.counts, cam, view.depth)[0]
            sel = (view.hair_mask >= 0.5) & np.isfinite(gt)
            if not sel.any():
                continue
            drawing = line_drawing(geom.strands.points, geom.strands.counts, cam, view.depth, line_px=args.line_px,
                                   supersample=args.supersample)
            for key, img in (("render", view.rgb), ("drawing", drawing)):
                om = orientation_map(img, mask=view.hair_mask)
                acc[key].append(np.degrees(undirected_angle_error(om.angle[sel], gt[sel])))
            acc["adjacent_gt"].append(adjacent_gt_difference(gt, sel))
            acc["gt_smoothed"].append(smoothed_gt_error(gt, sel))
        r = {f"median_{k}_deg": float(np.median(np.concatenate(v))) for k, v in acc.items() if v}
        adj = np.concatenate(acc["adjacent_gt"])
        r["adjacent_gt_over_30deg"] = float((adj > 30).mean())
        r["cpu_s"] = time.process_time() - c0
        res["styles"][style] = r
        print(f"{style:8s} {args.size} px: render {r['median_render_deg']:.1f}, drawing {r['median_drawing_deg']:.1f}, "
              f"GT smoothed {r['median_gt_smoothed_deg']:.1f}, adjacent GT {r['median_adjacent_gt_deg']:.1f} deg "
              f"({100 * r['adjacent_gt_over_30deg']:.0f}% > 30); {r['cpu_s']:.0f} s CPU", flush=True)
    res["machine"] = machine_info()
    return write_json(args.json, res)


if __name__ == "__main__":
    main()
