"""Time ``hairlib.metrics.evaluate_strands`` end to end on two procedural 50k x 100 hairstyles.

    python benchmarks/bench_metrics.py --strands 50000 --points 100 --json results/bench_metrics.json

The ground truth grows smooth random curves from roots on the upper half of a sphere of radius
0.1 m (outward, then bending down under a gravity-like pull, never entering the sphere). The
prediction is a perturbed copy: a smooth displacement field of about 2 mm, a random offset of
about 1 mm per strand, and 10 % of the strands regrown from new random roots.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import scipy

from hairlib.io.strandset import StrandSet
from hairlib.metrics import StrandMetricConfig, evaluate_strands

RADIUS = 0.1  # metres


def grow(n: int, points: int, rng: np.random.Generator) -> np.ndarray:
    """(n, points, 3) float64 strands, metres, roots on the upper hemisphere of radius RADIUS."""
    z = rng.uniform(0.0, 1.0, n)
    phi = rng.uniform(0.0, 2 * np.pi, n)
    r_xy = np.sqrt(1.0 - z**2)
    normal = np.stack([r_xy * np.cos(phi), r_xy * np.sin(phi), z], axis=1)
    length = rng.uniform(0.08, 0.25, n)
    step = (length / (points - 1))[:, None]
    curl = rng.uniform(0.0, 0.4, (n, 1))  # radians of random turn per step, smooth via momentum
    out = np.empty((n, points, 3))
    p, d = RADIUS * normal, normal.copy()
    turn = np.zeros((n, 3))
    out[:, 0] = p
    for i in range(1, points):
        turn = 0.8 * turn + 0.2 * rng.normal(size=(n, 3))
        d = d + curl * turn + 0.05 * np.array([0.0, 0.0, -1.0])
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        p = p + step * d
        r = np.linalg.norm(p, axis=1, keepdims=True)
        p = np.where(r < RADIUS, p * (RADIUS / r), p)  # stay outside the head sphere
        out[:, i] = p
    return out


def perturb(strands: np.ndarray, rng: np.random.Generator, regrow: float = 0.1) -> np.ndarray:
    """A different hairstyle near ``strands``: smooth ~2 mm field, ~1 mm per-strand offset, regrown strands."""
    k = rng.normal(size=(3, 3)) * 30.0  # spatial frequencies, 1/m
    phase = rng.uniform(0, 2 * np.pi, 3)
    field = 0.002 * np.sin(strands @ k + phase)
    out = strands + field + rng.normal(scale=0.001, size=(len(strands), 1, 3))
    pick = rng.random(len(strands)) < regrow
    out[pick] = grow(int(pick.sum()), strands.shape[1], rng)
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--strands", type=int, default=50000)
    ap.add_argument("--points", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None, help="write the timings and machine info here")
    args = ap.parse_args(argv)

    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    gt_arr = grow(args.strands, args.points, rng)
    pred_arr = perturb(gt_arr, rng)
    gt, pred = StrandSet.from_array(gt_arr), StrandSet.from_array(pred_arr)
    t_build = time.perf_counter() - t0

    load_before = os.getloadavg()
    t0, c0 = time.perf_counter(), time.process_time()
    table = evaluate_strands(pred, gt, "bench", "perturbed", StrandMetricConfig(max_strands=None))
    t_eval, c_eval = time.perf_counter() - t0, time.process_time() - c0
    load_after = os.getloadavg()

    print(table.to_string(index=False))
    print(f"evaluate_strands: {t_eval:.2f} s for {args.strands} x {args.points} points a side "
          f"(process CPU {c_eval:.2f} s over all threads; hairstyles built in {t_build:.2f} s; "
          f"1-min load average {load_before[0]:.2f} before, {load_after[0]:.2f} after)")
    result = {
        "strands": args.strands, "points": args.points, "seed": args.seed,
        "seconds_evaluate": t_eval, "cpu_seconds_evaluate": c_eval, "seconds_build": t_build,
        "loadavg_before": load_before, "loadavg_after": load_after,
        "table": table.to_dict(orient="records"),
        "platform": platform.platform(), "python": sys.version.split()[0], "cpu_count": os.cpu_count(),
        "numpy": np.__version__, "scipy": scipy.__version__,
        "pykdtree": importlib.metadata.version("pykdtree"),
    }
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
