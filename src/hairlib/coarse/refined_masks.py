"""Refined masks (issue #15): the hair / bust / person masks Stage I's surfaces render in every view.

Stage I fits f_hair and f_bust to all training views at once, so a mask error confined to a few
views (an eroded or dilated hair outline, a blob, a lost half) is outvoted by the others; the
masks its surfaces render are then closer to the truth than the inputs (benchmarks/
bench_coarse_masks.py: held-out hair IoU 0.700 -> 0.853 on a synthetic subject with corrupted
masks). Rule ``coarse`` writes them as ``coarse/masks_refined/{hair,bust,person}/NNN.png``, the
layout and PNG format of ``results/{subject}/masks/`` (:func:`hairlib.io.images.write_mask`, 0 or
255), for Stage II's render loss (``FineConfig.mask_source = "refined"``).

A pixel is hair when the first surface its camera ray meets is the hair mesh (``coarse/hair.ply``,
marching cubes of f_hair), bust when it is the bust mesh, person when it is either: the first-hit
ray casting of :func:`hairlib.coarse.evaluate.mask_ious` (embree, chunked in
:data:`hairlib.surface.visibility.RAY_CHUNK` rays). ``stride`` = s > 1 casts one ray through the centre of
each s x s pixel block and copies it to the block (nearest up-sampling), cutting the cost by s^2.

``summary.json`` holds, per view, the IoU of each refined mask against the input mask Stage I was
given (``results/{subject}/masks``), the view's split (``train`` / ``val`` held out / ``dropped`` by
Stage I / ``unsplit`` for the oracle), and, when the scene has ground truth (a synthetic subject: its
``scene/masks`` are the rendered truth, ``scene/gt/`` exists), the IoU of the refined *and* of the
input masks against the truth; plus means per split. Masks are binarised at 0.5.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Sequence

import numpy as np

log = logging.getLogger("hairlib")

KINDS = ("hair", "bust", "person")


def render_masks(joined, n_hair_faces: int, camera, stride: int = 1) -> dict[str, np.ndarray]:
    """First-hit masks of one view at the camera's full size.

    Args:
        joined: hair and bust as one trimesh (:func:`hairlib.surface.isosurface.join_meshes`), the
            camera's frame and units (metres for Stage I's meshes).
        n_hair_faces: faces [0, n_hair_faces) of ``joined`` are hair, the rest bust.
        camera: :class:`hairlib.io.scene_types.Camera` (OpenCV, same units as the mesh).
        stride: one ray every ``stride`` pixels, nearest up-sampled (module docstring).
    Returns:
        {"hair", "bust", "person"}: (H, W) bool, H = camera.height, W = camera.width.
    """
    from hairlib.surface.visibility import render_first_hit

    if stride < 1:
        raise ValueError(f"refined masks: stride must be >= 1, got {stride}")
    if stride > 1:  # rays through the block centres: pixel u of the shifted camera is u + (s - 1) / 2
        from dataclasses import replace as _replace

        K = np.array(camera.K, np.float64)
        K[0, 2] -= (stride - 1) / 2.0
        K[1, 2] -= (stride - 1) / 2.0
        camera = _replace(camera, K=K)
    face, _ = render_first_hit(joined, camera, stride)
    hair = (face >= 0) & (face < n_hair_faces)
    bust = face >= n_hair_faces
    H, W = int(camera.height), int(camera.width)
    out = {}
    for k, m in (("hair", hair), ("bust", bust), ("person", hair | bust)):
        if stride > 1:
            m = np.repeat(np.repeat(m, stride, 0), stride, 1)[:H, :W]
        out[k] = m
    return out


def _iou(a: np.ndarray, b: np.ndarray) -> float | None:
    """IoU of two bool masks (:func:`hairlib.coarse.export.mask_iou`), None when both are empty (JSON-safe)."""
    from hairlib.coarse.export import mask_iou

    v = mask_iou(a, b)
    return None if np.isnan(v) else v


def _read_bool(path: Path, shape: tuple[int, int]) -> np.ndarray:
    from hairlib.io.images import read_mask

    m = read_mask(path)
    if m.shape != shape:
        raise ValueError(f"{path}: mask is {m.shape[1]} x {m.shape[0]} px, the view's camera {shape[1]} x {shape[0]}")
    return m >= 0.5


def write_refined_masks(out_dir: str | Path, hair_mesh, bust_mesh, names: Sequence[str], cameras: Sequence,
                        input_masks_dir: str | Path, *, splits: dict[str, str] | None = None,
                        truth_masks: dict[str, dict[str, Path]] | None = None, stride: int = 1,
                        cameras_note: str = "scene cameras") -> dict:
    """Write ``out_dir/masks_refined/{hair,bust,person}/NNN.png`` and ``summary.json`` (module docstring).

    Args:
        out_dir: the coarse output folder (``results/{subject}/coarse`` or its temporary twin).
        hair_mesh, bust_mesh: Stage I's meshes (trimesh), metres, world frame.
        names: view names (NNN), one per camera.
        cameras: the views' cameras in metres (Camera objects).
        input_masks_dir: the masks Stage I was given (``results/{subject}/masks``); a view whose
            input mask is missing gets no input IoU (null).
        splits: view name -> "train" | "val" | "dropped" | "unsplit" (default "unsplit": no training, the oracle).
        truth_masks: kind -> view name -> path of the true mask (synthetic subjects), or None.
        stride: ray-casting stride in pixels (``CoarseConfig.refined_mask_stride``).
        cameras_note: what ``cameras`` are (recorded in the summary).
    Returns:
        the summary dict (also written to ``masks_refined/summary.json``).
    """
    from hairlib.io.images import write_mask
    from hairlib.surface.isosurface import join_meshes

    if len(names) != len(cameras):
        raise ValueError(f"refined masks: {len(names)} view names for {len(cameras)} cameras")
    t0 = time.perf_counter()
    root = Path(out_dir) / "masks_refined"
    inp = Path(input_masks_dir)
    joined, nh = join_meshes(hair_mesh, bust_mesh)
    splits = splits or {}
    views: dict[str, dict] = {}
    for name, cam in zip(names, cameras):
        pred = render_masks(joined, nh, cam, stride)
        shape = pred["hair"].shape
        row: dict = {"split": splits.get(name, "unsplit")}
        for k in KINDS:
            p = root / k / f"{name}.png"
            p.parent.mkdir(parents=True, exist_ok=True)
            write_mask(p, pred[k])
            row[f"{k}_pixels"] = int(pred[k].sum())
            src = inp / k / f"{name}.png"
            given = _read_bool(src, shape) if src.is_file() else None
            row[f"{k}_iou_vs_input"] = _iou(pred[k], given) if given is not None else None
            if truth_masks and name in truth_masks.get(k, {}):
                truth = _read_bool(truth_masks[k][name], shape)
                row[f"{k}_iou_vs_truth"] = _iou(pred[k], truth)
                row[f"input_{k}_iou_vs_truth"] = _iou(given, truth) if given is not None else None
        views[name] = row

    def mean(rows: list[dict], key: str) -> float | None:
        vals = [r[key] for r in rows if r.get(key) is not None]
        return float(np.mean(vals)) if vals else None

    keys = sorted({k for r in views.values() for k in r if "_iou_" in k})
    means = {}
    for split in sorted({r["split"] for r in views.values()}) + ["all views"]:
        rows = [r for r in views.values() if split == "all views" or r["split"] == split]
        means[split] = {"views": len(rows), **{k: mean(rows, k) for k in keys}}
    summary = {
        "what": "hair / bust / person masks rendered from Stage I's meshes (first hit of each pixel's camera ray: "
                "hair.ply -> hair, bust.ply -> bust, either -> person), binarised IoU at 0.5",
        "meshes": ["hair.ply", "bust.ply"], "cameras": cameras_note, "stride": int(stride),
        "input_masks": str(inp), "truth": "scene/masks (a synthetic subject's rendered truth)" if truth_masks else None,
        "means": means, "views": views, "seconds": round(time.perf_counter() - t0, 2),
    }
    root.mkdir(parents=True, exist_ok=True)
    (root / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    m = means["all views"]
    log.info("coarse: refined masks for %d views in %.1f s (stride %d): hair IoU vs input %s%s -> %s", len(views),
             summary["seconds"], stride, _fmt(m.get("hair_iou_vs_input")),
             f", vs truth {_fmt(m.get('hair_iou_vs_truth'))} (input {_fmt(m.get('input_hair_iou_vs_truth'))})"
             if truth_masks else "", root)
    return summary


def _fmt(v) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def truth_mask_paths(scene) -> dict[str, dict[str, Path]] | None:
    """kind -> view name -> true mask path, for a scene with ground truth (``scene/gt/`` strands or bust)
    and its own masks; None otherwise (a real subject's scene masks are inputs, not truth)."""
    if scene.gt_strands is None and scene.gt_bust is None:
        return None
    out: dict[str, dict[str, Path]] = {}
    for kind, paths in (("hair", scene.hair_mask_paths), ("bust", scene.bust_mask_paths),
                        ("person", (scene.meta or {}).get("person_mask_paths"))):
        if paths:
            out[kind] = dict(zip(scene.names, map(Path, paths)))
    return out or None


def metric_cameras_from_unit(cams, centre: np.ndarray, radius: float) -> list:
    """Unit-frame cameras (Stage I's, e.g. with learned pose corrections) back to metres.

    A unit-frame camera x / r = R X_unit + t_u with X_unit = (X - centre) / r is, in metres,
    x = R X + (r t_u - R centre).

    Args:
        cams: :class:`hairlib.geometry.cameras.CameraBatch`, unit frame.
        centre: (3,) metres; radius: metres (``CoarseData.centre``, ``CoarseData.radius``).
    Returns:
        list of :class:`hairlib.io.scene_types.Camera`, metres.
    """
    from hairlib.io.scene_types import Camera

    out = []
    for c in cams.to_cameras():
        R = np.asarray(c.R, np.float64)
        out.append(Camera(c.K, R, radius * np.asarray(c.t, np.float64) - R @ np.asarray(centre, np.float64),
                          c.width, c.height))
    return out
