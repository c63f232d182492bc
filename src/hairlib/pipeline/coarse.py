"""Entry function of rule ``coarse`` (Stage I, issue #13): hair and bust SDFs, orientation field.

Training keeps its checkpoints in ``results/{subject}/runs/coarse-<key>/`` (the key hashes the
resolved config, the Stage I code and the input files), outside the rule's output folder, so a
killed job resumes there; the finished folder ``results/{subject}/coarse/`` (written atomically)
holds the contract's files and a copy of the final checkpoint, and (``cfg.write_refined_masks``)
``masks_refined/``: the hair / bust / person masks the final meshes render in every view of the
scene, with ``summary.json`` (IoU against the input masks and, for synthetic subjects, the truth;
:mod:`hairlib.coarse.refined_masks`), for Stage II's ``mask_source = "refined"`` (issue #15).
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from pathlib import Path

from .common import atomic_output_dir, publish_file

log = logging.getLogger("hairlib")


def _run_key(cfg, inputs: list[Path]) -> str:
    from dataclasses import replace

    from ..prior.training import file_sha256
    from ..provenance import package_hash
    from ..stage_config import config_hash

    # the refined-mask and export clean-up settings act after training: fixed here so that changing
    # them does not retrain
    trained = replace(cfg, write_refined_masks=True, refined_mask_stride=1, export_domain=True,
                      min_component_hair=0.01, min_component_bust=1.0, bust_extent="head")
    h = hashlib.sha256(f"{config_hash(trained)}|{package_hash('hairlib.coarse')}".encode())
    for root in inputs:
        files = sorted(p for p in root.rglob("*") if p.is_file()) if root.is_dir() else [root]
        for p in files:
            h.update(f"{p.relative_to(root) if root.is_dir() else p.name}:{file_sha256(p)}".encode())
    return h.hexdigest()[:12]


def coarse(scene_dir: str | Path, masks_dir: str | Path, orientation_dir: str | Path, head_dir: str | Path,
           out_dir: str | Path, cfg, *, run_root: str | Path | None = None, threads: int | None = None) -> Path:
    """Rule ``coarse``: train Stage I (backend ``cfg.backend``: grid | mlp) or build the GT oracle.

    Args:
        scene_dir, masks_dir, orientation_dir, head_dir: results/{subject}/{scene,masks,orientation,head}.
        out_dir: results/{subject}/coarse (replaced atomically when complete).
        cfg: the resolved :class:`hairlib.coarse.config.CoarseConfig`.
        run_root: where run folders live (default: ``out_dir``'s parent / "runs").
        threads: torch CPU threads (the rule's ``threads``); None leaves torch's setting.
    Returns:
        out_dir (with ``masks_refined/`` when ``cfg.write_refined_masks``).
    """
    from ..coarse.config import CoarseConfig
    from ..device import configure_torch
    from ..provenance import run_info
    from ..stage_config import config_hash, write_config

    if not isinstance(cfg, CoarseConfig):
        raise ValueError(f"coarse: expected a CoarseConfig, got {type(cfg).__name__}")
    scene_dir, masks_dir, orientation_dir, head_dir, out_dir = map(
        Path, (scene_dir, masks_dir, orientation_dir, head_dir, out_dir))
    if cfg.backend == "oracle":
        from ..coarse.oracle import build_oracle

        with atomic_output_dir(out_dir) as tmp:
            build_oracle(scene_dir, head_dir, tmp, cfg)
            if not (tmp / "config.json").is_file():
                write_config(cfg, tmp / "config.json")
            if cfg.write_refined_masks:
                _refined_masks(tmp, scene_dir, masks_dir, head_dir, cfg)
        return out_dir

    from ..coarse.data import load_coarse_data
    from ..coarse.export import export_fields, validation
    from ..coarse.trainer import CoarseTrainer

    device = configure_torch(cfg.device, threads)
    key = _run_key(cfg, [scene_dir / "cameras.npz", masks_dir, orientation_dir, head_dir / "head.obj",
                         head_dir / "transform.json"])
    run_dir = Path(run_root) if run_root is not None else out_dir.parent / "runs"
    run_dir = run_dir / f"coarse-{key}"
    t0 = time.perf_counter()
    data = load_coarse_data(scene_dir, masks_dir, orientation_dir, head_dir, cfg, device)
    trainer = CoarseTrainer(data, cfg, run_dir, device)

    def on_log(step: int) -> None:  # held-out IoU in the curve every cfg.val_every steps
        if cfg.val_every and step % cfg.val_every == 0:
            v = validation(trainer.fields, data, cfg, None)
            trainer.curve[-1].update(hair_iou=round(v["hair_iou"], 4), bust_iou=round(v["bust_iou"], 4))
            log.info("coarse: step %d: held-out hair IoU %.3f, bust IoU %.3f", step, v["hair_iou"], v["bust_iou"])

    summary = trainer.train(on_log=on_log)
    t_train = time.perf_counter() - t0
    with atomic_output_dir(out_dir) as tmp:
        write_config(cfg, tmp / "config.json")
        mesh_info = export_fields(trainer.fields, data, cfg, tmp)
        val = validation(trainer.fields, data, cfg, tmp)
        refined = _refined_masks(tmp, scene_dir, masks_dir, head_dir, cfg, data, trainer) \
            if cfg.write_refined_masks else None
        if trainer.ckpt.last_path is not None:
            publish_file(trainer.ckpt.last_path, tmp / "checkpoints" / trainer.ckpt.last_path.name)
        metrics = {
            "backend": cfg.backend, "device": str(device), "config_hash": config_hash(cfg), "run_dir": str(run_dir),
            "views": data.names, "train_views": [data.names[i] for i in data.train],
            "val_views": [data.names[i] for i in data.val], "dropped_views": data.dropped,
            "steps": summary["steps"], "train_seconds": round(t_train, 1),
            "rays_per_step": cfg.rays_per_step, "final_losses": summary["curve"][-1] if summary["curve"] else {},
            "curve": summary["curve"], "validation": val, "hair_iou": val["hair_iou"], "bust_iou": val["bust_iou"],
            "inv_s": float(trainer.fields.inv_s().detach()), **mesh_info,
            "refined_masks": None if refined is None else {"means": refined["means"], "seconds": refined["seconds"]},
            "run": run_info(),
        }
        (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2, default=str) + "\n")
    log.info("coarse: done in %.1f s: held-out hair IoU %.3f, bust IoU %.3f (%s) -> %s", time.perf_counter() - t0,
             val["hair_iou"], val["bust_iou"], val["on"], out_dir)
    return out_dir


def _refined_masks(tmp: Path, scene_dir: Path, masks_dir: Path, head_dir: Path, cfg, data=None, trainer=None) -> dict:
    """Write ``tmp/masks_refined/`` from ``tmp/{hair,bust}.ply`` for every view of the scene.

    Cameras: the scene's, in metres; for the views Stage I trained with camera refinement on, its
    corrected poses (the meshes were fitted to those). Splits from ``data`` (train / val / dropped);
    the oracle (no ``data``) marks every view "unsplit".
    """
    from ..coarse.data import _metric_scene
    from ..coarse.refined_masks import metric_cameras_from_unit, truth_mask_paths, write_refined_masks
    from ..io.meshes import read_mesh
    from ..io.scene import load_scene  # the scene folder's own masks (the metric scene drops them)

    for name in ("hair.ply", "bust.ply"):
        if not (tmp / name).is_file():
            raise ValueError(f"{tmp / name}: missing; refined masks are rendered from Stage I's meshes "
                             f"(set coarse.write_refined_masks: false to skip them)")
    scene, _ = _metric_scene(scene_dir, head_dir)
    cams = list(scene.cameras)
    note = "scene cameras (metres)"
    splits: dict[str, str] = {}
    if data is not None:
        splits = {n: "dropped" for n in scene.names}
        splits.update({data.names[i]: "train" for i in data.train})
        splits.update({data.names[i]: "val" for i in data.val})
        if cfg.refine_cameras and trainer is not None:
            import torch

            with torch.no_grad():
                fixed = metric_cameras_from_unit(trainer.cameras(), data.centre, data.radius)
            where = {n: i for i, n in enumerate(scene.names)}
            for k, n in enumerate(data.names):
                cams[where[n]] = fixed[k]
            note = "Stage I's refined cameras (metres) for the views it kept, the scene's for dropped views"
    return write_refined_masks(tmp, read_mesh(tmp / "hair.ply"), read_mesh(tmp / "bust.ply"), scene.names, cams,
                               masks_dir, splits=splits, truth_masks=truth_mask_paths(load_scene(scene_dir)),
                               stride=cfg.refined_mask_stride, cameras_note=note)
