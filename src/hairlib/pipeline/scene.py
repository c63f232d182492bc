"""Entry functions of the scene rules: synthetic_subject, import_scene, synthetic_video, frames, colmap."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .common import atomic_output_dir, resolve_config

log = logging.getLogger("hairlib")

def synthetic_subject(out_dir: str | Path, config: Any, *, layout: str = "scene") -> Path:
    """Rule ``synthetic_subject``: generate a subject with ground truth into ``out_dir`` (its
    resolved config also as ``out_dir/config.json``).

    Args:
        config: a :class:`hairlib.synth.subject.SyntheticSubjectConfig` or a dict of its fields
            (the workflow's, profile sizes resolved; a ``rig`` key is the field ``layout``).
        layout: "scene" (hairlib scene folder) or "h3ds" (the H3DS layout, millimetres).
    """
    from ..stage_config import write_config
    from ..synth.subject import SyntheticSubjectConfig, generate_subject

    if isinstance(config, dict) and "rig" in config:  # the config calls the camera layout 'rig'
        config = {**{k: v for k, v in config.items() if k != "rig"}, "layout": config["rig"]}
    cfg = resolve_config(config, SyntheticSubjectConfig, "synthetic")
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        generate_subject(tmp, cfg, layout=layout)
        write_config(cfg, tmp / "config.json")
    log.info("synthetic subject written to %s", out_dir)
    return out_dir


def import_scene(source: str | Path, kind: str, out_dir: str | Path) -> Path:
    """Rule ``import_scene``: validate a 'multiview' scene folder or convert an 'h3ds' one into
    hairlib's scene folder (metres, NeuS cameras, PNG images) at ``out_dir``."""
    from ..io.h3ds import load_h3ds
    from ..io.images import read_image, read_mask
    from ..io.scene import load_scene, write_scene

    source, out_dir = Path(source), Path(out_dir)
    if kind == "multiview":
        scene = load_scene(source)
    elif kind == "h3ds":
        scene = load_h3ds(source)
    else:
        raise ValueError(f"import_scene: kind {kind!r} cannot be imported (expected 'multiview' or 'h3ds')")
    log.info("read %s scene %s: %d views", kind, source, scene.num_views)
    with atomic_output_dir(out_dir) as tmp:
        images = [read_image(p) for p in scene.image_paths]
        hair = [read_mask(p) for p in scene.hair_mask_paths] if scene.hair_mask_paths else None
        bust = [read_mask(p) for p in scene.bust_mask_paths] if scene.bust_mask_paths else None
        person = [read_mask(p) for p in scene.meta["person_mask_paths"]] if scene.meta.get("person_mask_paths") else None
        meta = {"source": str(source), "kind": kind, "units": "m"}
        write_scene(tmp, images=images, cameras=scene.cameras, hair_masks=hair, bust_masks=bust,
                    person_masks=person, scale_mat=scene.scale_mat, meta=meta, overwrite=True)
        gt_dir = tmp / "gt"
        for src in (scene.gt_strands, scene.gt_bust):
            if src is not None:
                gt_dir.mkdir(exist_ok=True)
                shutil.copy2(src, gt_dir / Path(src).name)
        h3 = scene.meta.get("h3ds")
        if h3 and h3.get("head_mesh"):
            gt_dir.mkdir(exist_ok=True)
            from ..io.meshes import read_mesh, write_mesh

            mesh = read_mesh(h3["head_mesh"])
            write_mesh(gt_dir / "scan.obj", np.asarray(mesh.vertices) / 1000.0, np.asarray(mesh.faces))
    return out_dir


def synthetic_video(out_dir: str | Path, settings: dict[str, Any]) -> Path:
    """Rule ``synthetic_video``: render a synthetic orbit video with ground truth
    (``hairlib.synth.video``: video.mp4, frames/, masks/, masks_hair/, gt/, truth.npz) into
    ``out_dir``, atomically.

    Args:
        settings: keys of :class:`hairlib.synth.video.OrbitVideoConfig` (config key
            ``subjects[].synthetic_video``); ``blurred`` a list of frame indices.
    Raises:
        ValueError naming the key: unknown or out-of-range settings; an OpenCV without mp4 output.
    """
    from ..synth.video import OrbitVideoConfig, render_orbit_video

    settings = dict(settings)
    fields = OrbitVideoConfig.__dataclass_fields__
    unknown = sorted(set(settings) - set(fields))
    if unknown:
        raise ValueError(f"config key 'synthetic_video': unknown key(s) {unknown}; known: {sorted(fields)}")
    if "blurred" in settings:
        settings["blurred"] = tuple(int(i) for i in settings["blurred"])
    cfg = OrbitVideoConfig(**settings)
    cfg.validate()
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        video = render_orbit_video(cfg, tmp)
        if video.video_path is None:
            raise ValueError(f"{out_dir}: this OpenCV build cannot write mp4 (fourcc mp4v); the frames rule needs one")
    log.info("synthetic orbit video (%d frames, %dx%d) written to %s", cfg.num_frames, cfg.width, cfg.height, out_dir)
    return out_dir


def video_frames(video: str | Path, out_dir: str | Path, config: Any) -> Path:
    """Rule ``frames``: select ``config.num_frames`` sharp frames of a video (or frame folder) spread
    in time or angle (:func:`hairlib.preprocess.frames.select_frames`), written atomically to
    ``out_dir`` (NNN.png + frames.csv + config.json); on error nothing is written and an older
    ``out_dir`` stays.

    Args:
        config: a :class:`hairlib.preprocess.config.VideoConfig` or a dict of its fields.
    """
    from ..preprocess.config import VideoConfig
    from ..preprocess.frames import select_frames
    from ..stage_config import write_config

    cfg = resolve_config(config, VideoConfig, "video")
    opts = {k: v for k, v in cfg.frames_options().items() if v is not None}
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        sel = select_frames(video, tmp, int(cfg.num_frames), **opts)
        write_config(cfg, tmp / "config.json")
    log.info("frames: %d of %d frames of %s selected (%s spread) -> %s", len(sel.paths), len(sel.records), video,
             sel.spread, out_dir)
    return out_dir


def video_scene(frames_dir: str | Path, out_dir: str | Path, *, work_dir: str | Path,
                options: dict[str, Any] | None = None, truth_dir: str | Path | None = None,
                threads: int | None = None) -> Path:
    """Rule ``colmap``: COLMAP SfM of the selected frames and the normalised scene folder
    (:func:`hairlib.preprocess.normalise.build_video_scene`), written atomically to ``out_dir``.
    The scene is in SfM units (scene.json ``scene_units: sfm``); the head rule finds the factor to
    metres. ``work_dir`` keeps COLMAP's database and sparse model.

    Args:
        options: keyword arguments of ``build_video_scene`` (matcher, camera_model).
        truth_dir: a synthetic orbit-video folder whose masks and ground truth go into the scene.
        threads: COLMAP's CPU threads (the rule's ``threads``; None: build_video_scene's default).
    """
    from ..preprocess.normalise import build_video_scene

    opts = {k: v for k, v in (options or {}).items() if v is not None}
    if threads is not None:
        opts["num_threads"] = int(threads)
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        scene = build_video_scene(frames_dir, tmp, work_dir=work_dir, truth_dir=truth_dir, overwrite=True, **opts)
    gt = scene.meta.get("ground_truth")
    log.info("video scene: %d views registered -> %s%s", scene.num_views, out_dir,
             f" (true sfm_to_metres {gt['sfm_to_metres']:.6g})" if gt else "")
    return out_dir

