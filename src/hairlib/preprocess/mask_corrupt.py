"""Deliberately wrong hair masks, to test how Stage I copes with imperfect masks (issue #15).

Real masks are wrong in places; on synthetic subjects we know the truth, so we corrupt the true
hair masks and check that fusing the views repairs them. Per view, one seeded recipe (drawn
once, then scaled by a *strength* s in [0, 1] found by bisection so that the view's IoU with
the truth lands near ``target_iou``):

* boundary error: erode or dilate (sign drawn per view) by s times ``max_band_px`` pixels (at
  most a fifth of the square root of the mask's area), a continuous radius (distance transform);
* false blobs: ``num_blobs`` ellipses within ``blob_reach`` mask widths of the hair's bounding
  box (mostly off the hair: background or face called hair), radii scaled by s;
* missed blobs: ``num_holes`` ellipses cut out of the hair, radii scaled by s.

``drop_views`` views (drawn by the seed) instead lose the hair on one side of a random line
through the hair's centroid: ``drop_frac`` of its area (default half), nothing else.
All masks are (H, W) bool, image pixels.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

log = logging.getLogger("hairlib.masks")


@dataclass(frozen=True)
class CorruptConfig:
    """How masks are corrupted (module docstring)."""

    target_iou: float = 0.7
    """Per-view IoU with the truth aimed at (views other than the dropped ones)."""
    max_band_px: float = 12.0
    """Erosion / dilation radius at strength 1, pixels."""
    num_blobs: int = 3
    """False-positive ellipses per view."""
    num_holes: int = 2
    """False-negative ellipses per view."""
    blob_reach: float = 0.35
    """Blob centres lie within the hair's bounding box grown by this fraction of its size."""
    drop_views: int = 1
    """Views that lose part of their hair along a line instead."""
    drop_frac: float = 0.5
    """Share of the hair area a dropped view loses."""
    seed: int = 0
    """Seeds every random choice."""

    def validate(self) -> None:
        """Raise ValueError naming the key when a value is out of range."""
        w = "preprocess/mask_corrupt.py CorruptConfig"
        if not 0.0 < self.target_iou < 1.0:
            raise ValueError(f"{w}: key 'target_iou' must be in (0, 1), got {self.target_iou}")
        if not 0.0 < self.drop_frac < 1.0:
            raise ValueError(f"{w}: key 'drop_frac' must be in (0, 1), got {self.drop_frac}")
        for k in ("num_blobs", "num_holes", "drop_views"):
            if int(getattr(self, k)) < 0:
                raise ValueError(f"{w}: key '{k}' must be >= 0")
        if self.max_band_px < 0 or self.blob_reach < 0:
            raise ValueError(f"{w}: keys 'max_band_px' and 'blob_reach' must be >= 0")


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks (1.0 when both are empty)."""
    u = float(np.logical_or(a, b).sum())
    return float(np.logical_and(a, b).sum()) / u if u else 1.0


@dataclass
class _Recipe:
    sign: int
    blobs: np.ndarray  # (K, 5) cx, cy, rx, ry (pixels at strength 1), angle degrees
    holes: np.ndarray


def _draw_recipe(mask: np.ndarray, rng: np.random.Generator, cfg: CorruptConfig) -> _Recipe:
    ys, xs = np.nonzero(mask)
    x0, x1, y0, y1 = xs.min(), xs.max(), ys.min(), ys.max()
    bw, bh = float(x1 - x0 + 1), float(y1 - y0 + 1)
    size = math.sqrt(float(mask.sum()))

    def ellipses(n: int, inside: bool) -> np.ndarray:
        out = np.zeros((n, 5))
        for k in range(n):
            if inside:
                j = int(rng.integers(len(xs)))
                cx, cy = float(xs[j]), float(ys[j])
            else:
                cx = float(rng.uniform(x0 - cfg.blob_reach * bw, x1 + cfg.blob_reach * bw))
                cy = float(rng.uniform(y0 - cfg.blob_reach * bh, y1 + cfg.blob_reach * bh))
            r = size * float(rng.uniform(0.12, 0.3))
            out[k] = (cx, cy, r, r * float(rng.uniform(0.4, 1.0)), float(rng.uniform(0, 180)))
        return out

    return _Recipe(sign=1 if rng.random() < 0.5 else -1, blobs=ellipses(cfg.num_blobs, False),
                   holes=ellipses(cfg.num_holes, True))


def _distances(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Euclidean distance (pixels) of each pixel to the mask (0 inside) and to the background (0 outside)."""
    m = mask.astype(np.uint8)
    return cv2.distanceTransform(1 - m, cv2.DIST_L2, 5), cv2.distanceTransform(m, cv2.DIST_L2, 5)


def _apply(mask: np.ndarray, rec: _Recipe, s: float, cfg: CorruptConfig, dist=None) -> np.ndarray:
    to_mask, to_bg = dist if dist is not None else _distances(mask)
    r = s * min(cfg.max_band_px, 0.2 * math.sqrt(float(mask.sum())))  # a band no wider than a fifth of the mask
    if rec.sign > 0:
        out = (to_mask <= r).astype(np.uint8)
    else:
        out = (to_bg > r).astype(np.uint8)
    for ells, val in ((rec.blobs, 1), (rec.holes, 0)):
        for cx, cy, rx, ry, ang in ells:
            ax = (max(1, int(round(s * rx))), max(1, int(round(s * ry))))
            if s > 0:
                cv2.ellipse(out, (int(round(cx)), int(round(cy))), ax, float(ang), 0, 360, val, -1)
    return out.astype(bool)


def corrupt_mask(mask: np.ndarray, rng: np.random.Generator, cfg: CorruptConfig | None = None) -> tuple[np.ndarray, dict]:
    """One view's corrupted mask (H, W) bool and its record (strength, IoU with ``mask``).

    An empty mask is returned unchanged (IoU 1). The strength is bisected (20 steps) for the
    IoU closest to ``cfg.target_iou``; IoU falls as strength grows, though not strictly (blobs
    may land on the hair), so the best strength seen is kept.
    """
    cfg = cfg or CorruptConfig()
    m = np.asarray(mask, bool)
    if not m.any():
        return m.copy(), {"kind": "none (empty mask)", "strength": 0.0, "iou": 1.0}
    rec = _draw_recipe(m, rng, cfg)
    dist = _distances(m)
    lo, hi, best = 0.0, 1.0, (math.inf, 0.0, m.copy())
    for _ in range(20):
        mid = 0.5 * (lo + hi)
        c = _apply(m, rec, mid, cfg, dist)
        v = iou(c, m)
        if abs(v - cfg.target_iou) < best[0]:
            best = (abs(v - cfg.target_iou), mid, c)
        if v > cfg.target_iou:
            lo = mid
        else:
            hi = mid
    if best[0] > 0.1:  # strength 1 is not enough: grow the recipe until the target is passed
        s = 1.0
        while s < 16.0 and iou(_apply(m, rec, s, cfg, dist), m) > cfg.target_iou:
            s *= 1.5
        c = _apply(m, rec, s, cfg, dist)
        best = (abs(iou(c, m) - cfg.target_iou), s, c)
    return best[2], {"kind": "dilate" if rec.sign > 0 else "erode", "strength": float(best[1]),
                     "iou": iou(best[2], m)}


def drop_half(mask: np.ndarray, rng: np.random.Generator, frac: float = 0.5) -> tuple[np.ndarray, dict]:
    """Remove the part of the hair on one side of a random line through its centroid holding
    ``frac`` of its area (the line is shifted along its normal to the exact quantile)."""
    m = np.asarray(mask, bool)
    ys, xs = np.nonzero(m)
    if len(xs) == 0:
        return m.copy(), {"kind": "none (empty mask)", "iou": 1.0}
    ang = float(rng.uniform(0, 2 * math.pi))
    proj = xs * math.cos(ang) + ys * math.sin(ang)
    cut = np.quantile(proj, frac)
    out = m.copy()
    out[ys[proj < cut], xs[proj < cut]] = False
    return out, {"kind": "drop", "angle_deg": math.degrees(ang), "dropped_frac": float((proj < cut).mean()),
                 "iou": iou(out, m)}


def corrupt_masks_dir(masks_dir: str | Path, out_dir: str | Path, cfg: CorruptConfig | None = None) -> dict:
    """Corrupt ``masks_dir/hair/NNN.png`` of every view into ``out_dir/{hair,bust,person}/NNN.png``.

    The person mask is kept and widened by any false hair (person = person | hair); bust =
    person minus hair. Writes ``out_dir/corrupt.json`` (config, per-view records, mean IoU of
    the corrupted views, the dropped views) and returns it. Views are processed in name order,
    each with its own generator ``default_rng([seed, index])``: the result depends only on the
    seed and the view list.
    """
    from hairlib.io.images import read_mask, write_mask

    cfg = cfg or CorruptConfig()
    cfg.validate()
    src, out = Path(masks_dir), Path(out_dir)
    names = sorted(p.stem for p in (src / "hair").glob("*.png"))
    if not names:
        raise ValueError(f"{src / 'hair'}: no hair masks to corrupt")
    person_dir = src / "person" if (src / "person").is_dir() else None
    if person_dir is None and not (src / "bust").is_dir():
        raise ValueError(f"{src}: needs person/ or bust/ beside hair/")
    pick = np.random.default_rng([cfg.seed, 999_983])
    dropped = sorted(pick.choice(names, size=min(cfg.drop_views, len(names)), replace=False).tolist())
    views = {}
    for i, name in enumerate(names):
        hair = read_mask(src / "hair" / f"{name}.png") >= 0.5
        if person_dir is not None:
            person = read_mask(person_dir / f"{name}.png") >= 0.5
        else:
            person = (read_mask(src / "bust" / f"{name}.png") >= 0.5) | hair
        rng = np.random.default_rng([cfg.seed, i])
        bad, rec = drop_half(hair, rng, cfg.drop_frac) if name in dropped else corrupt_mask(hair, rng, cfg)
        person_c = person | bad
        for sub, arr in (("hair", bad), ("bust", person_c & ~bad), ("person", person_c)):
            write_mask(out / sub / f"{name}.png", arr.astype(np.float32))
        views[name] = rec
    ious = [v["iou"] for k, v in views.items() if k not in dropped]
    report = {"config": asdict(cfg), "source": str(src), "views": views, "dropped_views": dropped,
              "mean_iou_corrupted": float(np.mean(ious)) if ious else None,
              "mean_iou_all": float(np.mean([v["iou"] for v in views.values()]))}
    out.mkdir(parents=True, exist_ok=True)
    (out / "corrupt.json").write_text(json.dumps(report, indent=2))
    log.info("mask corruption: %d views, mean hair IoU %.3f (dropped %s)", len(names), report["mean_iou_all"], dropped)
    return report
