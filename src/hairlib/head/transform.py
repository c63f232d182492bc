"""The metric scale of a subject's scene, from its head fit: ``results/{subject}/head/transform.json``.

``scene_to_metres`` f gives X_metres = f X_scene (same origin and axes as the scene's world
frame): 1 for metric scenes (synthetic, H3DS, multiview), 1 / s of the head fit for video scenes
in SfM units (:mod:`hairlib.head.fit` explains why). Every stage that reports metric quantities
of a subject reads it here (numpy only; no torch); Stage I reads the whole scene in metres
through :func:`hairlib.geometry.metric.load_metric_scene`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

TRANSFORM_FILE = "transform.json"
SCENE_UNITS = ("m", "sfm")


def read_transform(head_dir: str | Path) -> dict:
    """The checked contents of ``head_dir/transform.json`` (written by :func:`hairlib.head.fit.write_head_fit`).

    Raises:
        ValueError naming the file: missing, not JSON, or ``scene_to_metres`` / ``scene_units``
        missing or invalid.
    """
    p = Path(head_dir) / TRANSFORM_FILE
    if not p.is_file():
        raise ValueError(f"{p}: not found (the head rule writes it; rerun the head fit of this subject)")
    try:
        info = json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{p}: not valid JSON ({e})") from e
    f = info.get("scene_to_metres") if isinstance(info, dict) else None
    if isinstance(f, bool) or not isinstance(f, (int, float)) or not np.isfinite(f) or f <= 0:
        raise ValueError(f"{p}: key 'scene_to_metres' must be a finite number > 0, got {f!r}")
    if info.get("scene_units") not in SCENE_UNITS:
        raise ValueError(f"{p}: key 'scene_units' must be one of {list(SCENE_UNITS)}, got {info.get('scene_units')!r}")
    return info


def scene_to_metres(head_dir: str | Path) -> float:
    """The factor from the scene's units to metres, X_metres = f X_scene (``transform.json``).

    1 for metric scenes (synthetic, H3DS, multiview), 1 / s of the head fit for video scenes
    in SfM units. Every stage that reports metric quantities of a subject calls this.
    """
    return float(read_transform(head_dir)["scene_to_metres"])


def points_to_metres(points: np.ndarray, head_dir: str | Path) -> np.ndarray:
    """(..., 3) points (or any lengths) in scene units -> metres, same frame, scaled by
    :func:`scene_to_metres` (float64 copy)."""
    return np.asarray(points, dtype=np.float64) * scene_to_metres(head_dir)


def strands_to_metres(strands, head_dir: str | Path):
    """A :class:`hairlib.io.strandset.StrandSet` in scene units -> a new one in metres (points and
    thickness scaled by :func:`scene_to_metres`; counts, transparency, colours kept)."""
    from hairlib.io.strandset import StrandSet

    f = scene_to_metres(head_dir)
    return StrandSet(strands.points * np.float32(f), strands.counts,
                     None if strands.thickness is None else strands.thickness * np.float32(f),
                     strands.transparency, strands.colors, info=getattr(strands, "info", ""))
