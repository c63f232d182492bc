"""How far Stage II may trust Stage I's orientation field beta (issue #16).

Stage I fits beta to the per-view Gabor angles by L_dir, the confidence-weighted undirected angle
between the projected beta and the Gabor angle (hairlib.coarse.losses). Two random undirected 2D
directions differ by pi/4 on average, so an L_dir that stays near pi/4 at the end of training says
that the views' Gabor maps disagree with any 3D field: on our curly subject they are close to
random (benchmarks/reports/coarse_study/), and beta is then no better than noise. Stage II's
L_orient pulls strands toward beta with weight w_orient, so its weight should follow

    rho = clip(1 - mean L_dir / (pi/4), 0, 1),

the mean over the last ``tail`` share of Stage I's logged steps where L_dir is on:
w_orient_eff = w_orient x min(1, rho / rho_full). Observed rho (this project's preview Stage I):
straight 0.31-0.39, curly 0.03-0.11 (L_dir 0.48-0.54 and 0.70-0.76 rad).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

#: the mean undirected angle between two independent uniform 2D directions, radians
CHANCE_DIR = math.pi / 4


def orientation_reliability(coarse_metrics: dict, tail: float = 0.2) -> tuple[float | None, dict]:
    """rho of Stage I's beta from its training curve (``coarse/metrics.json``'s ``curve``).

    Args:
        coarse_metrics: the parsed ``results/{subject}/coarse/metrics.json`` of rule ``coarse``.
        tail: share (0, 1] of the last logged steps to average L_dir over.
    Returns:
        (rho in [0, 1], or None where Stage I has no L_dir curve, e.g. the ``oracle`` backend, whose
        beta is the ground truth), and a dict of what was read (mean L_dir in radians, entries used).
    """
    if not 0 < tail <= 1:
        raise ValueError(f"orientation_reliability: tail {tail} must lie in (0, 1]")
    curve = [c for c in coarse_metrics.get("curve") or [] if c.get("dir") and c["dir"] > 0]
    if not curve:
        return None, {"entries": 0}
    last = max(c["step"] for c in curve)
    first = min(c["step"] for c in curve)
    start = last - tail * (last - first)
    vals = [float(c["dir"]) for c in curve if c["step"] >= start]
    mean_dir = sum(vals) / len(vals)
    rho = min(1.0, max(0.0, 1.0 - mean_dir / CHANCE_DIR))
    return rho, {"mean_dir_rad": mean_dir, "entries": len(vals), "from_step": start, "to_step": last}


def scaled_orient_weight(w_orient: float, rho: float, rho_full: float) -> float:
    """w_orient x min(1, rho / rho_full); rho_full > 0 is the reliability that earns the full weight."""
    if rho_full <= 0:
        raise ValueError(f"config key 'fine.losses.orient_rho_full': {rho_full} must be > 0")
    return float(w_orient) * min(1.0, max(0.0, rho) / rho_full)


def read_coarse_metrics(coarse_dir: str | Path) -> dict:
    """``coarse_dir/metrics.json`` parsed; a clear error naming the file when it is missing or broken."""
    p = Path(coarse_dir) / "metrics.json"
    if not p.is_file():
        raise FileNotFoundError(f"{p}: missing (rule coarse writes it); needed by fine.losses.orient_scale 'reliability'")
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{p}: not valid JSON ({e})") from e
