"""Entry functions of the preprocessing rules: orientation, landmarks, head, masks, segnet."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .common import atomic_output_dir, publish_file

log = logging.getLogger("hairlib")

def orientation(scene_dir: str | Path, out_dir: str | Path, *, masks_dir: str | Path, threads: int | None = None) -> Path:
    """Rule ``orientation``: Gabor orientation maps of every view (``hairlib.preprocess.orientation``),
    masked by the hair masks of the ``masks`` rule (``masks_dir/hair/NNN.png``, every view required),
    written to a temporary sibling and renamed when complete."""
    from ..preprocess.orientation import compute_orientation_dir, set_workers

    set_workers(threads)  # the rule's threads (FFT and reduction workers)
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        compute_orientation_dir(scene_dir, tmp, masks_dir=masks_dir)
    return out_dir


def landmarks(scene_dir: str | Path, out_dir: str | Path, backend: str, options: dict[str, Any]) -> Path:
    """Rule ``landmarks``: 68-point iBUG landmarks of every view (``hairlib.preprocess.landmarks``)."""
    from ..preprocess.landmarks import detect_landmarks_dir

    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        lmk = detect_landmarks_dir(scene_dir, tmp, backend, **options)
    log.info("landmarks (%s): faces in %d of %d views", backend, int(lmk.has_face.sum()), len(lmk.has_face))
    return out_dir


def head_fit(scene_dir: str | Path, landmarks_dir: str | Path | None, out_dir: str | Path, model_cfg: dict[str, Any], *,
             masks_dir: str | Path, device: Any = "auto", threads: int | None = None,
             mesh: str | Path | None = None) -> Path:
    """Rule ``head``: fit the head model (config key ``head``) to the landmarks of every view (with
    ``head.silhouette``, also to the bust / person masks of the ``masks`` rule in ``masks_dir``), or,
    with ``head.backend: mesh``, to the head mesh / point cloud ``mesh`` (``hairlib.head.fit_mesh``).

    ``out_dir/transform.json`` gets the scene's metric factor (``scene_to_metres``: 1 / fit
    scale for SfM-unit video scenes, 1 for metric scenes; ``hairlib.head.scene_to_metres``)."""
    from ..device import configure_torch
    from ..head.fit import fit_head_dir
    from ..head.loading import load_head_model

    spec = model_cfg.get("model", "template")
    if spec == "template":
        model = None
    else:
        if not Path(spec).is_file():
            raise ValueError(f"config key 'head.model': {spec!r} is neither 'template' nor an existing file")
        model = load_head_model(spec, landmarks=model_cfg.get("landmark_embedding"), scalp=model_cfg.get("scalp"))
    out_dir = Path(out_dir)
    backend = model_cfg.get("backend", "landmarks")
    if backend == "mesh":
        from ..head.fit_mesh import fit_mesh_dir
        from ..head.template import template_head

        if mesh is None:
            raise ValueError("config key 'head.mesh': required with head.backend 'mesh'")
        with atomic_output_dir(out_dir) as tmp:
            mfit = fit_mesh_dir(scene_dir, mesh, tmp, model=model or template_head(),
                                device=str(configure_torch(device, threads)))
        log.info("head fit (mesh %s) written to %s: scale %.5g", mesh, out_dir, mfit.scale)
        return out_dir
    if backend != "landmarks" or landmarks_dir is None:
        raise ValueError(f"config key 'head.backend': {backend!r} needs its input (landmarks: the landmarks "
                         f"folder, mesh: head.mesh)")
    with atomic_output_dir(out_dir) as tmp:
        fit = fit_head_dir(scene_dir, landmarks_dir, tmp, masks_dir=masks_dir, model=model,
                           device=str(configure_torch(device, threads)), silhouette=bool(model_cfg.get("silhouette", False)))
    log.info("head fit written to %s: scale %.5g, scene units %s, scene_to_metres %.6g (transform.json)", out_dir,
             fit.scale, fit.scene_units, fit.scene_to_metres)
    return out_dir


def masks(scene_dir: str | Path, out_dir: str | Path, backend: str, options: dict[str, Any], *,
          segnet: str | Path | None = None, device: Any = "auto", threads: int | None = None) -> Path:
    """Rule ``masks``: hair / bust / person masks of every view (``hairlib.preprocess.masks``)."""
    from ..device import configure_torch
    from ..preprocess.masks import compute_masks_dir

    opts = dict(options)
    if backend in ("learned", "portrait"):
        if segnet is None:
            raise ValueError(f"masks: backend {backend!r} needs the trained network (rule segnet)")
        opts.update(model_path=str(segnet), device=str(configure_torch(device, threads)))
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        info = compute_masks_dir(scene_dir, tmp, backend, **opts)
    log.info("masks (%s) written to %s: %s", backend, out_dir, {k: v for k, v in info.items() if k != "views"})
    return out_dir


def segnet(out_pt: str | Path, config: Any, *, device: Any = "auto", threads: int = 1) -> Path:
    """Rule ``segnet``: train the segmentation network of the 'learned' mask backend on synthetic
    renders (data cache, checkpoints, config.json and reports in ``results/models/runs/segnet-<key>/``,
    the key hashing the resolved config, the code and the inputs through :func:`training_run_dir`;
    the data are rendered from the config, so there are no input files). Reports in ``<run>/reports/``:
    ``segnet_eval.{csv,md}`` (held-out synthetic IoU per class), ``astronaut_overlay.png`` and
    ``astronaut.md`` (the network on the real photo ``skimage.data.astronaut()``), ``segnet_train.json``.

    Args:
        config: a :class:`hairlib.preprocess.segnet_config.SegNetConfig` or its dict.
    """
    from ..preprocess.segnet_config import SegNetConfig
    from ..preprocess.segnet import train_segnet
    from .common import resolve_config, training_run_dir

    cfg = resolve_config(config, SegNetConfig, "segnet")
    out_pt = Path(out_pt)
    run = training_run_dir(out_pt, "segnet", cfg, [], code=("hairlib.preprocess.segnet",))
    path = train_segnet(run, config=cfg, device=device, threads=int(threads))
    publish_file(path, out_pt)
    return out_pt
