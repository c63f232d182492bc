"""What every mask backend shares (and the segmentation network's checks use): post-processing
(thresholding, hole filling, island removal, bust = person minus hair), the preview overlay and
the listing of a scene's views.

Below both :mod:`hairlib.preprocess.masks` (the backends and the folder entry) and
:mod:`hairlib.preprocess.segnet` (the learned backend's network), so neither imports the other
for it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

_VIEW = re.compile(r"^(\d{3})\.png$")


@dataclass
class PostprocessConfig:
    """Mask clean-up; areas are fractions of the image area (so any image size works).

    Attributes:
        threshold: probability above which a pixel is in the mask.
        max_hole_frac: holes (background components not touching the border) up to this area are filled.
        min_island_frac: foreground components below this area are dropped.
    """

    threshold: float = 0.5
    max_hole_frac: float = 0.002
    min_island_frac: float = 0.002


def _components(mask: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    return n, lab, stats


def drop_small_islands(mask: np.ndarray, min_area_px: int) -> np.ndarray:
    """(H, W) bool without the 8-connected foreground components smaller than ``min_area_px``."""
    n, lab, stats = _components(mask)
    keep = np.zeros(n, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= int(min_area_px)
    return keep[lab]


def fill_small_holes(mask: np.ndarray, max_area_px: int) -> np.ndarray:
    """(H, W) bool with background components up to ``max_area_px`` filled, unless they touch the border."""
    n, lab, stats = _components(~mask.astype(bool))
    h, w = mask.shape
    x, y, bw, bh, area = (stats[:, k] for k in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH,
                                                cv2.CC_STAT_HEIGHT, cv2.CC_STAT_AREA))
    border = (x == 0) | (y == 0) | (x + bw == w) | (y + bh == h)
    fill = (area <= int(max_area_px)) & ~border
    fill[0] = False  # label 0 is the foreground of the original mask
    return mask.astype(bool) | fill[lab]


@dataclass
class ViewMasks:
    """Binary masks of one view, (H, W) bool each; bust = person & ~hair."""

    hair: np.ndarray
    bust: np.ndarray
    person: np.ndarray


def postprocess_masks(hair_prob: np.ndarray, person_prob: np.ndarray, cfg: PostprocessConfig | None = None) -> ViewMasks:
    """Threshold, clean up (holes filled, islands dropped) and derive bust = person minus hair.

    Args:
        hair_prob, person_prob: (H, W) probabilities in [0, 1] (person includes the hair).
    """
    cfg = cfg or PostprocessConfig()
    hp, pp = np.asarray(hair_prob, np.float32), np.asarray(person_prob, np.float32)
    if hp.ndim != 2 or hp.shape != pp.shape:
        raise ValueError(f"preprocess/mask_common.py postprocess_masks: need two equal (H, W) maps, got {hp.shape}, {pp.shape}")
    area = hp.size
    hole, island = max(1, int(cfg.max_hole_frac * area)), max(1, int(cfg.min_island_frac * area))
    hair = fill_small_holes(drop_small_islands(hp > cfg.threshold, island), hole)
    person = fill_small_holes(drop_small_islands((pp > cfg.threshold) | hair, island), hole) | hair
    bust = drop_small_islands(person & ~hair, island)
    return ViewMasks(hair=hair, bust=bust, person=hair | bust)


def overlay(image: np.ndarray, hair: np.ndarray, bust: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 preview: hair tinted red, bust tinted green (masks (H, W) in [0, 1])."""
    x = image.astype(np.float32)
    for m, col in ((hair, (255, 40, 40)), (bust, (40, 220, 40))):
        a = 0.5 * np.clip(m, 0, 1)[..., None]
        x = x * (1 - a) + a * np.asarray(col, np.float32)
    return np.clip(x, 0, 255).astype(np.uint8)


def list_view_images(scene_dir: str | Path) -> list[tuple[str, Path]]:
    """(view name, path) of ``<scene>/images/NNN.png`` in order (no decoding)."""
    img_dir = Path(scene_dir) / "images"
    if not img_dir.is_dir():
        raise ValueError(f"{img_dir}: missing images folder")
    views = sorted((m.group(1), p) for p in img_dir.iterdir() if (m := _VIEW.match(p.name)))
    if not views:
        raise ValueError(f"{img_dir}: no images (expected 000.png, 001.png, ...)")
    return views
