"""Realism of diffusion-prior hairstyles against the training hairstyles (issue #16's target).

The measure is shared by the prior's own report (``hairlib.prior.train_diffusion.evaluate_diffusion``)
and ``benchmarks/bench_prior_realism.py``:

* mean strand length (metres) and mean curvature (mean |b_l x b_(l+1)| of unit segment directions) over
  every strand of every hairstyle (:func:`hairlib.prior.sampler.strand_stats`);
* the share of strand points inside the bust mesh, over points 1..L-1. The root (point 0) is left out:
  it lies on the scalp, where the inside test is a coin toss, so counting it put a floor of half a point
  in L (0.5 % at L = 100) under every hairstyle, the training ones included;
* the share of those points deeper than 2 mm inside (Stage II's own bound on penetration).

Targets (issue #16): length and curvature means within 25 % of the training set's, inside share < 1 %.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

LENGTH_TOL = 0.25
CURVATURE_TOL = 0.25
INSIDE_MAX = 0.01
DEEP_DEPTH_M = 0.002


def realism_stats(hairstyles: Sequence[Any], head, collider, stats: Sequence[dict] | None = None) -> dict[str, float]:
    """Pooled realism figures of a list of StrandSets (world, metres, uniform point counts).

    Args:
        hairstyles: StrandSets rooted on ``head``'s scalp.
        head: the HeadModel (its ``meta['head_center']`` or vertex mean orients ``dir_out``).
        collider: a :class:`hairlib.synth.collision.BustCollider` of the bust.
        stats: the hairstyles' :func:`hairlib.prior.sampler.strand_stats`, when the caller has them.
    Returns:
        ``length_mean_m``, ``curvature_mean``, ``dir_up_mean``, ``dir_out_mean``, ``inside_share``
        (points 1..L-1 inside the bust, mean over hairstyles), ``deep_share`` (deeper than 2 mm) and
        ``hairstyles``.
    """
    from hairlib.prior.sampler import strand_stats

    if not hairstyles:
        raise ValueError("hairlib.prior.realism: no hairstyles to measure")
    if stats is None:
        centre = np.asarray(head.meta.get("head_center", head.v_template.mean(0)), np.float64)
        stats = [strand_stats(s, centre) for s in hairstyles]
    inside, deep = [], []
    for s in hairstyles:
        pts = s.as_array()[:, 1:].reshape(-1, 3)
        inside.append(float(collider.inside(pts).mean()))
        deep.append(float((collider.signed_distance(pts) < -DEEP_DEPTH_M).mean()))
    pool = {k: np.concatenate([s[k] for s in stats]) for k in ("length", "curvature", "dir_up", "dir_out")}
    return {"length_mean_m": float(pool["length"].mean()), "curvature_mean": float(pool["curvature"].mean()),
            "dir_up_mean": float(pool["dir_up"].mean()), "dir_out_mean": float(pool["dir_out"].mean()),
            "inside_share": float(np.mean(inside)), "deep_share": float(np.mean(deep)),
            "hairstyles": len(hairstyles)}


def realism_verdict(sample: dict[str, float], reference: dict[str, float]) -> dict[str, Any]:
    """Ratios of ``sample`` to ``reference`` (both from :func:`realism_stats`) and whether each target holds."""
    lr = sample["length_mean_m"] / max(reference["length_mean_m"], 1e-12)
    cr = sample["curvature_mean"] / max(reference["curvature_mean"], 1e-12)
    ok_l, ok_c, ok_i = abs(lr - 1) <= LENGTH_TOL, abs(cr - 1) <= CURVATURE_TOL, sample["inside_share"] < INSIDE_MAX
    return {"length_ratio": float(lr), "curvature_ratio": float(cr), "length_ok": bool(ok_l),
            "curvature_ok": bool(ok_c), "inside_ok": bool(ok_i), "meets": bool(ok_l and ok_c and ok_i)}
