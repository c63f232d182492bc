"""Entry function of rule ``h3ds_eval``: the H3DS protocol on one subject's predicted surfaces."""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .common import atomic_file

log = logging.getLogger("hairlib")


def predicted_landmarks_m(head_dir: str | Path, head_model: str = "template") -> dict[str, np.ndarray]:
    """The six H3DS landmarks of a subject's head fit, metres, world frame.

    The 68 iBUG landmarks are the head model's barycentric embedding evaluated on the fitted bust
    ``head_dir/head.obj`` (its vertices in the model's order), then reduced by
    :data:`hairlib.metrics.h3ds.IBUG68_TO_H3DS`.

    Raises:
        ValueError naming head.obj when its vertex count is not the model's.
    """
    from ..head import load_head_model, template_head
    from ..io.meshes import read_mesh
    from ..metrics.h3ds import six_landmarks

    path = Path(head_dir) / "head.obj"
    verts = np.asarray(read_mesh(path).vertices, np.float64)
    model = template_head() if head_model == "template" else load_head_model(head_model)
    if len(verts) != len(model.v_template):
        raise ValueError(f"{path}: {len(verts)} vertices, the head model {model.name!r} has {len(model.v_template)}")
    lm = model.landmarks(verts)
    return six_landmarks([f"lmk{k:02d}" for k in range(68)], lm, str(path))


def read_surfaces(paths: Sequence[str | Path]) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate meshes (hair.ply, bust.ply, ...): (N, 3) vertices and (F, 3) faces (file units)."""
    from ..io.meshes import read_mesh

    verts, faces, n = [], [], 0
    for p in paths:
        m = read_mesh(p)
        if len(m.vertices) == 0:
            raise ValueError(f"{p}: empty mesh")
        verts.append(np.asarray(m.vertices, np.float64))
        faces.append(np.asarray(m.faces, np.int64) + n)
        n += len(m.vertices)
    return np.concatenate(verts), np.concatenate(faces)


def h3ds_eval(source: str | Path, surfaces: Sequence[str | Path], head_dir: str | Path, subject: str, method: str,
              out_csv: str | Path, settings: dict | None = None, *, head_model: str = "template"):
    """Rule ``h3ds_eval``: the toolkit's protocol (:mod:`hairlib.metrics.h3ds`) on one subject.

    Args:
        source: the subject's H3DS folder (config key ``subjects[].path``), millimetres.
        surfaces: predicted meshes in the scene's world frame, metres (``coarse/hair.ply``,
            ``coarse/bust.ply``).
        head_dir: the subject's head fit (``results/{subject}/head``), for the predicted landmarks.
        settings: keys of :class:`hairlib.metrics.h3ds.H3DSEvalConfig`.
    Returns:
        The tidy table written to ``out_csv`` (:data:`hairlib.metrics.h3ds.TIDY_COLUMNS`, two rows:
        face and full_head).
    """
    import pandas as pd

    from ..head import scene_to_metres
    from ..metrics.h3ds import TIDY_COLUMNS, H3DSEvalConfig, evaluate_h3ds, load_h3ds_ground_truth, tidy_rows

    s = dict(settings or {})
    unknown = sorted(set(s) - set(H3DSEvalConfig.__dataclass_fields__))
    if unknown:
        raise ValueError(f"config key 'h3ds_eval': unknown key(s) {unknown}")
    cfg = H3DSEvalConfig(**s)
    log.info("config: %s", json.dumps(cfg.__dict__, sort_keys=True))
    gt_v, gt_f, gt_lm, face = load_h3ds_ground_truth(source, cfg.face_region)
    f = scene_to_metres(head_dir)
    pv, pf = read_surfaces(surfaces)
    pred_lm = {k: v * f * 1000.0 for k, v in predicted_landmarks_m(head_dir, head_model).items()}
    res = evaluate_h3ds(pv * f * 1000.0, pred_lm, gt_v, gt_f, gt_lm, face, cfg, pred_faces=pf)
    df = pd.DataFrame(tidy_rows(res, subject, method), columns=list(TIDY_COLUMNS))
    out_csv = Path(out_csv)
    tmp = atomic_file(out_csv)
    df.to_csv(tmp, index=False, float_format="%.4f")
    tmp.replace(out_csv)
    log.info("H3DS protocol of %s:\n%s", subject, df.to_string(index=False))
    return df
