"""Head/bust models in FLAME's layout: the procedural template, model I/O, and the metric scale
of a subject's scene from its head fit.

Metric scale (issue #4): ``results/{subject}/head/transform.json`` holds ``scene_to_metres``
(X_metres = f X_scene; 1 for metric scenes, 1 / s of the head fit for video scenes in SfM units).
Downstream stages call :func:`scene_to_metres` and convert with :func:`points_to_metres` and
:func:`strands_to_metres` (:mod:`hairlib.head.transform`, numpy only). This package imports only
numpy modules (model, template, transform), so importing it loads no torch and a rule's code
fingerprint does not cover the head fit unless it uses it.
"""

from __future__ import annotations

from hairlib.head.loading import load_head_model
from hairlib.head.model import HeadModel
from hairlib.head.template import build_template_head, template_head
from hairlib.head.transform import points_to_metres, scene_to_metres, strands_to_metres

__all__ = ["HeadModel", "build_template_head", "load_head_model", "points_to_metres", "scene_to_metres",
           "strands_to_metres", "template_head"]
