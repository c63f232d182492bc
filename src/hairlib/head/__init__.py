"""Head/bust models in FLAME's layout: the procedural template, model I/O, and the metric scale
of a subject's scene from its head fit.

Metric scale (issue #4): ``results/{subject}/head/transform.json`` holds ``scene_to_metres``
(X_metres = f X_scene; 1 for metric scenes, 1 / s of the head fit for video scenes in SfM units).
Downstream stages call :func:`scene_to_metres` and convert with :func:`points_to_metres` and
:func:`strands_to_metres` (these import :mod:`hairlib.head.fit`, and torch, only when called).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hairlib.head.model import HeadModel, load_head_model
from hairlib.head.template import build_template_head, template_head


def scene_to_metres(head_dir: str | Path) -> float:
    """The factor from a subject's scene units to metres, read from ``head_dir/transform.json``
    (see :func:`hairlib.head.fit.scene_to_metres`). Raises ValueError naming the file."""
    from hairlib.head.fit import scene_to_metres as _f

    return _f(head_dir)


def points_to_metres(points: np.ndarray, head_dir: str | Path) -> np.ndarray:
    """(..., 3) points in scene units -> metres (float64), same frame (``hairlib.head.fit.points_to_metres``)."""
    from hairlib.head.fit import points_to_metres as _f

    return _f(points, head_dir)


def strands_to_metres(strands, head_dir: str | Path):
    """A StrandSet in scene units -> a new StrandSet in metres (``hairlib.head.fit.strands_to_metres``)."""
    from hairlib.head.fit import strands_to_metres as _f

    return _f(strands, head_dir)


__all__ = ["HeadModel", "build_template_head", "load_head_model", "points_to_metres", "scene_to_metres",
           "strands_to_metres", "template_head"]
