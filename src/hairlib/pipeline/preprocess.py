"""Entry functions of the preprocessing rules: orientation, landmarks, head, masks, segnet."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..stage_config import config_dict, write_config
from .common import atomic_output_dir, publish_file

log = logging.getLogger("hairlib")

def _start(stage: str, cfg: Any) -> None:
    """First line of an entry function: the resolved config it runs with (also its ``config.json``)."""
    log.info("%s: resolved config %s", stage, json.dumps(config_dict(cfg), sort_keys=True))


def orientation(scene_dir: str | Path, out_dir: str | Path, config: Any = None, *, masks_dir: str | Path,
                threads: int | None = None) -> Path:
    """Rule ``orientation``: Gabor orientation maps of every view (``hairlib.preprocess.orientation``),
    masked by the hair masks of the ``masks`` rule (``masks_dir/hair/NNN.png``, every view required),
    written to a temporary sibling and renamed when complete, with ``config.json`` (the resolved config).

    Args:
        config: a :class:`hairlib.preprocess.orientation.OrientationConfig` or its dict (the rule's
            ``config`` param, config key ``orientation``); None: the class defaults (the paper's bank).
    """
    from ..preprocess.orientation import OrientationConfig, compute_orientation_dir, set_workers
    from .common import resolve_config

    cfg = OrientationConfig() if config is None else resolve_config(config, OrientationConfig, "orientation")
    _start("orientation", cfg)
    set_workers(threads)  # the rule's threads (FFT and reduction workers)
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        compute_orientation_dir(scene_dir, tmp, cfg, masks_dir=masks_dir)
        write_config(cfg, tmp / "config.json")
    return out_dir


def landmarks(scene_dir: str | Path, out_dir: str | Path, config: Any, *, venv: str | Path | None = None) -> Path:
    """Rule ``landmarks``: 68-point iBUG landmarks of every view (``hairlib.preprocess.landmarks``),
    with ``config.json`` (the resolved config) beside them.

    Args:
        config: a :class:`hairlib.preprocess.landmarks_config.LandmarksConfig` or its dict (the rule's
            ``config`` param: config key ``subjects[<id>].landmarks``, backend resolved).
        venv: the MediaPipe venv of the 'mediapipe' backend (workflow key ``mediapipe_venv``).
    """
    from ..preprocess.landmarks import detect_landmarks_dir
    from ..preprocess.landmarks_config import LandmarksConfig
    from .common import resolve_config

    cfg = resolve_config(config, LandmarksConfig, "landmarks")
    _start("landmarks", cfg)
    options = cfg.options(None if venv is None else str(venv))
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        lmk = detect_landmarks_dir(scene_dir, tmp, cfg.backend, **options)
        write_config(cfg, tmp / "config.json")
    log.info("landmarks (%s): faces in %d of %d views", cfg.backend, int(lmk.has_face.sum()), len(lmk.has_face))
    return out_dir


def head_fit(scene_dir: str | Path, landmarks_dir: str | Path | None, out_dir: str | Path, config: Any, *,
             masks_dir: str | Path, device: Any = "auto", threads: int | None = None,
             mesh: str | Path | None = None) -> Path:
    """Rule ``head``: fit the head model (config key ``head``) to the landmarks of every view (with
    ``head.silhouette``, also to the bust / person masks of the ``masks`` rule in ``masks_dir``), or,
    with ``head.backend: mesh``, to the head mesh / point cloud ``mesh`` (``hairlib.head.fit_mesh``).

    ``out_dir/transform.json`` gets the scene's metric factor (``scene_to_metres``: 1 / fit
    scale for SfM-unit video scenes, 1 for metric scenes; ``hairlib.head.scene_to_metres``);
    ``out_dir/config.json`` the resolved config.

    Args:
        config: a :class:`hairlib.head.config.HeadConfig` or its dict (the rule's ``config`` param).
        mesh: the 'mesh' backend's input file (default: ``config.mesh``).
    """
    from ..device import configure_torch
    from ..head.config import HeadConfig
    from ..head.fit import fit_head_dir
    from ..head.loading import load_head_model
    from .common import resolve_config

    cfg = resolve_config(config, HeadConfig, "head")
    _start("head", cfg)
    spec = cfg.model
    if spec == "template":
        model = None
    else:
        if not Path(spec).is_file():
            raise ValueError(f"config key 'head.model': {spec!r} is neither 'template' nor an existing file")
        model = load_head_model(spec, landmarks=cfg.landmark_embedding, scalp=cfg.scalp)
    out_dir = Path(out_dir)
    if cfg.backend == "mesh":
        from ..head.fit_mesh import fit_mesh_dir
        from ..head.template import template_head

        mesh = mesh if mesh is not None else cfg.mesh
        if mesh is None:
            raise ValueError("config key 'head.mesh': required with head.backend 'mesh'")
        with atomic_output_dir(out_dir) as tmp:
            mfit = fit_mesh_dir(scene_dir, mesh, tmp, model=model or template_head(),
                                device=str(configure_torch(device, threads)), settings=cfg.mesh_fit)
            write_config(cfg, tmp / "config.json")
        log.info("head fit (mesh %s) written to %s: scale %.5g", mesh, out_dir, mfit.scale)
        return out_dir
    if landmarks_dir is None:
        raise ValueError("config key 'head.backend': 'landmarks' needs the landmarks folder (rule landmarks)")
    with atomic_output_dir(out_dir) as tmp:
        fit = fit_head_dir(scene_dir, landmarks_dir, tmp, masks_dir=masks_dir, model=model,
                           device=str(configure_torch(device, threads)), silhouette=cfg.silhouette,
                           **cfg.fit_kwargs())
        write_config(cfg, tmp / "config.json")
    log.info("head fit written to %s: scale %.5g, scene units %s, scene_to_metres %.6g (transform.json)", out_dir,
             fit.scale, fit.scene_units, fit.scene_to_metres)
    return out_dir


def masks(scene_dir: str | Path, out_dir: str | Path, config: Any, *, segnet: str | Path | None = None,
          device: Any = "auto", threads: int | None = None, venv: str | Path | None = None) -> Path:
    """Rule ``masks``: hair / bust / person masks of every view (``hairlib.preprocess.masks``), with
    ``config.json`` (the resolved config) beside ``masks.json``.

    Args:
        config: a :class:`hairlib.preprocess.masks_config.MasksConfig` or its dict (the rule's
            ``config`` param: config key ``subjects[<id>].masks``, backend resolved).
        segnet: the trained network (rule segnet) of the 'learned' and 'portrait' backends.
        venv: the MediaPipe venv of the 'portrait' backend (workflow key ``mediapipe_venv``).
    """
    from ..device import configure_torch
    from ..preprocess.masks import compute_masks_dir
    from ..preprocess.masks_config import MasksConfig
    from .common import resolve_config

    cfg = resolve_config(config, MasksConfig, "masks")
    _start("masks", cfg)
    backend = cfg.backend
    opts = cfg.options()
    if backend in ("learned", "portrait"):
        if segnet is None:
            raise ValueError(f"masks: backend {backend!r} needs the trained network (rule segnet)")
        opts.update(model_path=str(segnet), device=str(configure_torch(device, threads)))
    if backend == "portrait":
        opts["venv"] = None if venv is None else str(venv)
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        info = compute_masks_dir(scene_dir, tmp, backend, **opts)
        write_config(cfg, tmp / "config.json")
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
