"""The mask folder every stage after ``masks`` reads: ``results/{subject}/masks/{hair,bust,person}/NNN.png``.

Written by the ``masks`` rule (:func:`hairlib.preprocess.masks.compute_masks_dir`: 8-bit PNGs,
0 / 255; person = hair + bust). Later rules (orientation, head, Stage I) take that folder as an
input and read it through :func:`read_view_mask`; a missing file is an error naming the view,
never an unmasked run. (``scene/masks/`` is only the *input* of the ``provided`` mask backend.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hairlib.io.images import read_mask

MASK_KINDS = ("hair", "bust", "person")


def mask_path(masks_dir: str | Path, kind: str, view: str) -> Path:
    """``masks_dir/<kind>/<view>.png``; ``kind`` one of :data:`MASK_KINDS`."""
    if kind not in MASK_KINDS:
        raise ValueError(f"io/masks.py: mask kind must be one of {list(MASK_KINDS)}, got {kind!r}")
    return Path(masks_dir) / kind / f"{view}.png"


def read_view_mask(masks_dir: str | Path, kind: str, view: str, shape: tuple[int, int] | None = None) -> np.ndarray:
    """The (H, W) float32 mask in [0, 1] of one view from the masks folder.

    Args:
        masks_dir: the ``masks`` rule's output folder.
        kind: "hair", "bust" or "person".
        view: the view name ("000", ...).
        shape: the expected (H, W) (its image's size), checked when given.
    Raises:
        ValueError naming the view and the file: missing, unreadable, or of another size.
    """
    p = mask_path(masks_dir, kind, view)
    if not p.is_file():
        raise ValueError(f"view {view}: {kind} mask {p} not found (the masks rule writes "
                         f"{Path(masks_dir) / kind}/NNN.png for every view; rerun it)")
    m = read_mask(p)
    if shape is not None and m.shape != tuple(shape):
        raise ValueError(f"view {view}: {kind} mask {p} is {m.shape[1]}x{m.shape[0]} (W x H) but its image is "
                         f"{shape[1]}x{shape[0]}")
    return m


def read_view_masks(masks_dir: str | Path, kind: str, views: list[str],
                    shapes: list[tuple[int, int]] | None = None) -> list[np.ndarray]:
    """:func:`read_view_mask` of every view (``shapes``: the images' (H, W), checked when given)."""
    return [read_view_mask(masks_dir, kind, v, None if shapes is None else shapes[i]) for i, v in enumerate(views)]
