"""One entry point per workflow rule. ``workflow/scripts/*.py`` unpack Snakemake's objects and
call exactly one of these; the command line (``hairlib.cli``) calls the same functions."""

from __future__ import annotations

import contextlib
import logging
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

log = logging.getLogger("hairlib")


class _Tee:
    """A text stream writing to several streams (stderr and the job's log file)."""

    def __init__(self, *streams) -> None:
        self.streams = streams

    def write(self, text: str) -> int:
        for s in self.streams:
            s.write(text)
            s.flush()
        return len(text)

    def flush(self) -> None:
        for s in self.streams:
            s.flush()

    def isatty(self) -> bool:
        return False


def setup_logging(log_path: str | Path | None = None, level: int = logging.INFO) -> None:
    """Send logging and everything written to stderr (tracebacks included) to stderr and,
    when given, to ``log_path`` (Snakemake's ``log:`` file)."""
    if log_path:
        Path(log_path).parent.mkdir(parents=True, exist_ok=True)
        log_file = open(log_path, "w", buffering=1)  # noqa: SIM115 - lives as long as the job
        sys.stderr = _Tee(sys.__stderr__, log_file)
        sys.stdout = _Tee(sys.__stdout__, log_file)
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s",
                        handlers=[logging.StreamHandler(sys.stderr)], force=True)


@contextlib.contextmanager
def atomic_output_dir(out_dir: str | Path) -> Iterator[Path]:
    """Yield a temporary sibling of ``out_dir`` that replaces ``out_dir`` only when the block
    completes, so a failed or killed job never leaves a half-written folder (or loses the old one
    before a new one is complete)."""
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.tmp-", dir=out_dir.parent))
    try:
        yield tmp
        if out_dir.exists():
            shutil.rmtree(out_dir)
        tmp.rename(out_dir)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def synthetic_subject(out_dir: str | Path, settings: dict[str, Any], *, layout: str = "scene") -> Path:
    """Rule ``synthetic_subject``: generate a subject with ground truth into ``out_dir``.

    Args:
        settings: keys of :class:`hairlib.synth.subject.SyntheticSubjectConfig` (profile sizes
            already resolved by the workflow).
        layout: "scene" (hairlib scene folder) or "h3ds" (the H3DS layout, millimetres).
    """
    from .synth.subject import SyntheticSubjectConfig, generate_subject

    settings = dict(settings)
    if "rig" in settings:  # the config calls the camera layout 'rig' ('layout' is scene vs h3ds)
        settings["layout"] = settings.pop("rig")
    fields = SyntheticSubjectConfig.__dataclass_fields__
    unknown = sorted(set(settings) - set(fields))
    if unknown:
        raise ValueError(f"synthetic subject settings: unknown key(s) {unknown}; known: {sorted(fields)}")
    cfg = SyntheticSubjectConfig(**settings)
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        generate_subject(tmp, cfg, layout=layout)
    log.info("synthetic subject written to %s", out_dir)
    return out_dir


def import_scene(source: str | Path, kind: str, out_dir: str | Path) -> Path:
    """Rule ``import_scene``: validate a 'multiview' scene folder or convert an 'h3ds' one into
    hairlib's scene folder (metres, NeuS cameras, PNG images) at ``out_dir``."""
    from .io.h3ds import load_h3ds
    from .io.images import read_image, read_mask
    from .io.scene import load_scene, write_scene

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
            from .io.meshes import read_mesh, write_mesh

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
    from .synth.video import OrbitVideoConfig, render_orbit_video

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


def video_frames(video: str | Path, out_dir: str | Path, *, num_frames: int, options: dict[str, Any] | None = None) -> Path:
    """Rule ``frames``: select ``num_frames`` sharp frames of a video (or frame folder) spread in
    time or angle (:func:`hairlib.preprocess.frames.select_frames`), written atomically to
    ``out_dir`` (NNN.png + frames.csv); on error nothing is written and an older ``out_dir`` stays.

    Args:
        options: other keyword arguments of ``select_frames`` (spread, max_height, min_sharpness,
            blur_quantile, rotate); None values are dropped.
    """
    from .preprocess.frames import select_frames

    opts = {k: v for k, v in (options or {}).items() if v is not None}
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        sel = select_frames(video, tmp, int(num_frames), **opts)
    log.info("frames: %d of %d frames of %s selected (%s spread) -> %s", len(sel.paths), len(sel.records), video,
             sel.spread, out_dir)
    return out_dir


def video_scene(frames_dir: str | Path, out_dir: str | Path, *, work_dir: str | Path,
                options: dict[str, Any] | None = None, truth_dir: str | Path | None = None) -> Path:
    """Rule ``colmap``: COLMAP SfM of the selected frames and the normalised scene folder
    (:func:`hairlib.preprocess.normalise.build_video_scene`), written atomically to ``out_dir``.
    The scene is in SfM units (scene.json ``scene_units: sfm``); the head rule finds the factor to
    metres. ``work_dir`` keeps COLMAP's database and sparse model.

    Args:
        options: keyword arguments of ``build_video_scene`` (matcher, camera_model, num_threads).
        truth_dir: a synthetic orbit-video folder whose masks and ground truth go into the scene.
    """
    from .preprocess.normalise import build_video_scene

    opts = {k: v for k, v in (options or {}).items() if v is not None}
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        scene = build_video_scene(frames_dir, tmp, work_dir=work_dir, truth_dir=truth_dir, overwrite=True, **opts)
    gt = scene.meta.get("ground_truth")
    log.info("video scene: %d views registered -> %s%s", scene.num_views, out_dir,
             f" (true sfm_to_metres {gt['sfm_to_metres']:.6g})" if gt else "")
    return out_dir


def find_gt_strands(scene_dir: str | Path) -> Path:
    """The ground-truth strands file of a scene folder (``gt/strands.<ext>``)."""
    from .io.strands import SUPPORTED_EXTENSIONS

    gt = Path(scene_dir) / "gt"
    for ext in SUPPORTED_EXTENSIONS:
        if (gt / f"strands{ext}").is_file():
            return gt / f"strands{ext}"
    raise ValueError(f"{gt}: no ground-truth strands file (gt/strands.<ext> with ext in {list(SUPPORTED_EXTENSIONS)})")


def baseline(scene_dir: str | Path, method: str, out: str | Path, *, offset_mm: float = 2.5,
             direction: Sequence[float] = (1.0, 0.0, 0.0)) -> Path:
    """Rule ``baseline``: reference predictions that need no reconstruction.

    'gt' is the ground truth itself (upper bound: 100 at every threshold); 'gt_offset' is the
    ground truth moved rigidly by ``offset_mm`` along ``direction`` (a known degradation: with
    2.5 mm it scores 0 at 2 mm and 100 at 3 and 4 mm).
    """
    from .io.strands import read_strands, write_strands
    from .io.strandset import StrandSet

    gt = read_strands(find_gt_strands(scene_dir))
    if method == "gt":
        pred = gt
    elif method == "gt_offset":
        d = np.asarray(direction, dtype=np.float64)
        if d.shape != (3,) or not np.isfinite(d).all() or np.linalg.norm(d) == 0:
            raise ValueError(f"config key 'evaluation.offset_direction': {list(direction)} is not a non-zero 3-vector")
        shift = (d / np.linalg.norm(d) * offset_mm / 1000.0).astype(np.float32)
        pred = StrandSet(gt.points + shift, gt.counts, gt.thickness, gt.transparency, gt.colors,
                         info=f"ground truth moved {offset_mm} mm")
    else:
        raise ValueError(f"baseline: unknown method {method!r} (expected 'gt' or 'gt_offset')")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".tmp" + out.suffix)
    write_strands(tmp, pred)
    tmp.replace(out)
    log.info("baseline %s: %d strands -> %s", method, pred.num_strands, out)
    return out


def evaluate(pred_path: str | Path, gt_path: str | Path, subject: str, method: str, out_csv: str | Path,
             settings: dict[str, Any] | None = None):
    """Rule ``evaluate_strands``: precision / recall / F-score and Chamfer of one prediction.

    ``gt_path`` may be a strands file or a scene folder holding ``gt/strands.*``.
    Returns the tidy table it wrote.
    """
    from .io.strands import read_strands
    from .metrics.strands import StrandMetricConfig, evaluate_strands

    gt_path = Path(gt_path)
    if gt_path.is_dir():
        gt_path = find_gt_strands(gt_path)
    s = dict(settings or {})
    cfg = StrandMetricConfig(
        num_points=int(s.get("num_points", 100)),
        thresholds=tuple(tuple(map(float, t)) for t in s.get("thresholds", ((2, 20), (3, 30), (4, 40)))),
        max_strands=s.get("max_strands", 50000),
        seed=int(s.get("seed", 0)),
    )
    pred, gt = read_strands(pred_path), read_strands(gt_path)
    log.info("evaluating %s (%d strands) against %s (%d strands)", pred_path, pred.num_strands, gt_path, gt.num_strands)
    df = evaluate_strands(pred, gt, subject=subject, method=method, config=cfg)
    out_csv = Path(out_csv)
    out_csv.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_csv.with_suffix(".tmp.csv")
    df.to_csv(tmp, index=False, float_format="%.4f")
    tmp.replace(out_csv)
    log.info("\n%s", df.to_string(index=False))
    return df


def tables(csvs: Sequence[str | Path], out_csv: str | Path, out_md: str | Path, out_tex: str | Path) -> None:
    """Rule ``tables``: the tidy table across subjects and methods, and its paper-layout renders."""
    from .metrics.tables import write_tables

    write_tables([Path(c) for c in csvs], Path(out_csv), Path(out_md), Path(out_tex))
    log.info("tables written: %s, %s, %s", out_csv, out_md, out_tex)


def orientation(scene_dir: str | Path, out_dir: str | Path) -> Path:
    """Rule ``orientation``: Gabor orientation maps of every view (``hairlib.preprocess.orientation``),
    written to a temporary sibling and renamed when complete."""
    from .preprocess.orientation import compute_orientation_dir

    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        compute_orientation_dir(scene_dir, tmp)
    return out_dir


def landmarks(scene_dir: str | Path, out_dir: str | Path, backend: str, options: dict[str, Any]) -> Path:
    """Rule ``landmarks``: 68-point iBUG landmarks of every view (``hairlib.preprocess.landmarks``)."""
    from .preprocess.landmarks import detect_landmarks_dir

    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        lmk = detect_landmarks_dir(scene_dir, tmp, backend, **options)
    log.info("landmarks (%s): faces in %d of %d views", backend, int(lmk.has_face.sum()), len(lmk.has_face))
    return out_dir


def head_fit(scene_dir: str | Path, landmarks_dir: str | Path, out_dir: str | Path, model_cfg: dict[str, Any], *,
             device: str = "auto") -> Path:
    """Rule ``head``: fit the head model (config key ``head``) to the landmarks of every view.

    ``out_dir/transform.json`` gets the scene's metric factor (``scene_to_metres``: 1 / fit
    scale for SfM-unit video scenes, 1 for metric scenes; ``hairlib.head.scene_to_metres``)."""
    from .device import resolve_device
    from .head.fit import fit_head_dir
    from .head.model import load_head_model

    spec = model_cfg.get("model", "template")
    if spec == "template":
        model = None
    else:
        if not Path(spec).is_file():
            raise ValueError(f"config key 'head.model': {spec!r} is neither 'template' nor an existing file")
        model = load_head_model(spec, landmarks=model_cfg.get("landmark_embedding"), scalp=model_cfg.get("scalp"))
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        fit = fit_head_dir(scene_dir, landmarks_dir, tmp, model=model,
                           device=str(resolve_device(device)), silhouette=bool(model_cfg.get("silhouette", False)))
    log.info("head fit written to %s: scale %.5g, scene units %s, scene_to_metres %.6g (transform.json)", out_dir,
             fit.scale, fit.scene_units, fit.scene_to_metres)
    return out_dir


# ---------------------------------------------------------------- hair priors (issue #5)
#: hairstyles of the diffusion prior's texture dataset, per profile (full hairstyles, unlike the
#: VAE's strand dataset; texel re-rooting needs density, not 10k strands). Seeds start at
#: TEXTURE_SEED_BASE, disjoint from evaluation subjects (< 10,000) and the VAE's dataset.
TEXTURE_PROFILES: dict[str, dict[str, int]] = {
    "test": {"num_hairstyles": 3, "num_strands": 1000, "num_augment": 1},
    "preview": {"num_hairstyles": 40, "num_strands": 3000, "num_augment": 2},
    "paper": {"num_hairstyles": 343, "num_strands": 10000, "num_augment": 4},
}
TEXTURE_SEED_BASE = 5_000_000


def _atomic_file(out: Path) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    return out.with_name(out.stem + ".tmp" + out.suffix)


def strand_dataset(out_npz: str | Path, *, profile: str, seed: int = 0, usc_dir: str | None = None,
                   usc_scale: float = 1.0) -> Path:
    """Rule ``strand_dataset``: aligned training strands for the strand VAE (procedural
    hairstyles, or USC-HairSalon ``.data`` files when ``usc_dir`` is set)."""
    from .prior.dataset import build_strand_dataset
    from .prior.train_vae import vae_profile

    sizes = vae_profile(profile)["dataset"]
    out = Path(out_npz)
    tmp = _atomic_file(out)
    build_strand_dataset(tmp, num_hairstyles=int(sizes["num_hairstyles"]),
                         strands_per_hairstyle=int(sizes["strands_per_hairstyle"]), seed=int(seed),
                         usc_dir=usc_dir, usc_scale=float(usc_scale))
    tmp.replace(out)
    return out


def training_run_dir(out_pt: Path, name: str, profile: str, seed: int, inputs: Sequence[str | Path]) -> Path:
    """``results/prior/runs/<name>-<key>/``: checkpoints, curves, reports and samples of one training run.

    The key hashes the profile, seed, hairlib's prior code and the input files, so a rerun after
    an interruption resumes from its checkpoints, while a changed setting, input or code starts
    a fresh run instead of resuming an incompatible one.
    """
    import hashlib

    from .prior.training import file_sha256
    from .provenance import code_hash

    h = hashlib.sha256(f"{profile}|{seed}|{code_hash('prior')}".encode())
    for p in inputs:
        h.update(file_sha256(p).encode())
    return Path(out_pt).parent / "runs" / f"{name}-{h.hexdigest()[:12]}"


def strand_vae(dataset_npz: str | Path, out_pt: str | Path, *, profile: str, device: str = "auto",
               seed: int = 0) -> Path:
    """Rule ``strand_vae``: train E and G; checkpoints, curves and the held-out report go to
    :func:`training_run_dir`, and a killed run resumes from there."""
    from .prior.train_vae import train_strand_vae

    out_pt = Path(out_pt)
    run = training_run_dir(out_pt, "strand_vae", profile, seed, [dataset_npz])
    path = train_strand_vae(dataset_npz, run, profile=profile, device=device, seed=int(seed), resume=True)
    shutil.copy2(path, _atomic_file(out_pt))
    _atomic_file(out_pt).replace(out_pt)
    log.info("strand VAE: %s (run folder %s)", out_pt, run)
    return out_pt


def hairstyle_textures(vae_pt: str | Path, out_npz: str | Path, *, profile: str, seed: int = 0) -> Path:
    """Rule ``hairstyle_textures``: latent scalp textures of procedural hairstyles (with
    whole-hairstyle augmentations), encoded by the trained strand VAE."""
    import time

    from .head.template import template_head
    from .prior.textures import build_texture_dataset
    from .prior.vae import load_strand_vae
    from .synth.hairstyle import HairstyleParams, generate_hairstyle

    if profile not in TEXTURE_PROFILES:
        raise ValueError(f"config key 'profile': unknown profile {profile!r}; choose one of {sorted(TEXTURE_PROFILES)}")
    sizes = TEXTURE_PROFILES[profile]
    rng = np.random.default_rng(TEXTURE_SEED_BASE + int(seed))
    head = template_head()
    styles, lengths, partings = ("straight", "wavy", "curly"), ("short", "medium", "long"), ("none", "center", "left", "right")
    hairstyles = []
    t0 = time.perf_counter()
    for k in range(int(sizes["num_hairstyles"])):
        params = HairstyleParams(style=styles[k % 3], length=lengths[(k // 3) % 3], parting=partings[int(rng.integers(4))],
                                 num_strands=int(sizes["num_strands"]), clumping=float(rng.uniform(0, 0.8)),
                                 noise=float(rng.uniform(0, 0.8)), seed=TEXTURE_SEED_BASE + 1000 * int(seed) + k)
        hairstyles.append(generate_hairstyle(head, params).as_array())
        log.info("hairstyle %d/%d (%s, %s) grown; %.0f s so far", k + 1, sizes["num_hairstyles"], params.style,
                 params.length, time.perf_counter() - t0)
    vae = load_strand_vae(vae_pt, "cpu")
    out = Path(out_npz)
    tmp = _atomic_file(out)
    build_texture_dataset(tmp, hairstyles, vae, head, num_augment=int(sizes["num_augment"]), seed=int(seed))
    tmp.replace(out)
    log.info("texture dataset %s: %d hairstyles x %d copies", out, len(hairstyles), 1 + int(sizes["num_augment"]))
    return out


def diffusion_prior(textures_npz: str | Path, vae_pt: str | Path, out_pt: str | Path, *, profile: str,
                    device: str = "auto", seed: int = 0) -> Path:
    """Rule ``diffusion_prior``: train the EDM denoiser on the latent textures (checkpoints,
    curves, samples and the evaluation report beside the output; resumes)."""
    from .prior.train_diffusion import train_diffusion_prior

    out_pt = Path(out_pt)
    run = training_run_dir(out_pt, "diffusion", profile, seed, [textures_npz, vae_pt])
    path = train_diffusion_prior(textures_npz, vae_pt, run, profile=profile, device=device, seed=int(seed),
                                 resume=True)
    shutil.copy2(path, _atomic_file(out_pt))
    _atomic_file(out_pt).replace(out_pt)
    log.info("diffusion prior: %s (run folder %s)", out_pt, run)
    return out_pt


def masks(scene_dir: str | Path, out_dir: str | Path, backend: str, options: dict[str, Any], *,
          segnet: str | Path | None = None, device: str = "auto") -> Path:
    """Rule ``masks``: hair / bust / person masks of every view (``hairlib.preprocess.masks``)."""
    from .device import resolve_device
    from .preprocess.masks import compute_masks_dir

    opts = dict(options)
    if backend == "learned":
        if segnet is None:
            raise ValueError("masks: backend 'learned' needs the trained network (rule segnet)")
        opts.update(model_path=str(segnet), device=str(resolve_device(device)))
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        info = compute_masks_dir(scene_dir, tmp, backend, **opts)
    log.info("masks (%s) written to %s: %s", backend, out_dir, {k: v for k, v in info.items() if k != "views"})
    return out_dir


def segnet(out_pt: str | Path, *, profile: str, device: str = "auto", seed: int = 0) -> Path:
    """Rule ``segnet``: train the segmentation network of the 'learned' mask backend on synthetic
    renders (data cache, checkpoints and reports in ``results/models/runs/segnet-<key>/``, the key
    hashing profile, seed and code). Reports in ``<run>/reports/``: ``segnet_eval.{csv,md}``
    (held-out synthetic IoU per class), ``astronaut_overlay.png`` and ``astronaut.md`` (the
    network on the real photo ``skimage.data.astronaut()``), ``segnet_train.json``."""
    import hashlib

    from .preprocess.segnet import train_segnet
    from .provenance import code_hash

    out_pt = Path(out_pt)
    key = hashlib.sha256(f"{profile}|{seed}|{code_hash('preprocess', 'synth', 'head')}".encode()).hexdigest()[:12]
    run = out_pt.parent / "runs" / f"segnet-{key}"
    path = train_segnet(run, profile=profile, device=device, seed=int(seed))
    shutil.copy2(path, _atomic_file(out_pt))
    _atomic_file(out_pt).replace(out_pt)
    return out_pt
