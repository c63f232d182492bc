"""Entry function of rule ``fine``: Stage II strand fitting of one subject with one named method
(or one of the two no-learning baselines), writing ``results/{subject}/fine/{method}/``."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

log = logging.getLogger("hairlib")


def load_surface_points(surface_dir: str | Path) -> np.ndarray:
    """(K, 3) float32 points of S (metres) from ``surface/points.npz``; ValueError naming the file."""
    f = Path(surface_dir) / "points.npz"
    if not f.is_file():
        raise ValueError(f"{f}: no visible-surface points (rule surface writes them)")
    with np.load(f) as z:
        if "points" not in z.files:
            raise ValueError(f"{f}: lacks key 'points'")
        p = np.asarray(z["points"], np.float32)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0 or not np.isfinite(p).all():
        raise ValueError(f"{f}: key 'points' must be finite (K, 3) with K > 0, got {p.shape}")
    return p


def _run_key(cfg, method: str, inputs: list[Path]) -> str:
    """The key of a training run's folder ``fine/runs/<method>-<key>/``: the method, the training config
    (:func:`hairlib.fine.config.training_config`: the export-only fields do not count, so changing them
    re-exports from the finished checkpoint), the code that trains (``build_inputs`` and ``orient_weight``
    here and the hairlib modules they import, trainer, losses and render loss among them; the export code
    does not count) and the contents of the ``inputs`` files and folders (missing ones are skipped)."""
    from ..fine.config import training_config
    from ..prior.training import file_sha256
    from ..provenance import entry_hash
    from ..stage_config import config_hash

    code = "|".join(entry_hash(f"hairlib.pipeline.fine:{fn}") for fn in ("build_inputs", "orient_weight"))
    h = hashlib.sha256(f"{method}|{config_hash(training_config(cfg))}|{code}".encode())
    for root in inputs:
        files = sorted(p for p in root.rglob("*") if p.is_file()) if root.is_dir() else [root] if root.is_file() else []
        for p in files:
            h.update(f"{p.relative_to(root) if root.is_dir() else p.name}:{file_sha256(p)}".encode())
    return h.hexdigest()[:12]


def _training_files(scene_dir: Path, coarse_dir: Path, surface_dir, head_dir: Path, masks_dir, vae_pt, diffusion_pt,
                    cfg) -> list[Path]:
    """The files and folders a fit reads (its run key hashes them): the priors, Stage I's grids and S, the
    head fit, the cameras, and with a render loss the images and its hair masks."""
    from ..fine.config import uses_render

    files = [Path(vae_pt), Path(diffusion_pt) if diffusion_pt else None, coarse_dir / "hair_sdf.npz",
             coarse_dir / "bust_sdf.npz", Path(surface_dir) / "points.npz", head_dir / "head.obj", head_dir / "fit.json",
             head_dir / "transform.json",
             scene_dir / "cameras.npz"]
    if uses_render(cfg):
        from ..fine.render_loss import hair_mask_dir

        files += [scene_dir / "images", hair_mask_dir(cfg, masks_dir, coarse_dir)[0]]
    return [f for f in files if f is not None]


def _preview(path: Path, strands, scene, views: tuple[int, ...] = (0, 4, 8), max_strands: int = 2000) -> None:
    """Input images with the strands' points projected on them (one panel per view)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import torch

    from ..geometry.cameras import CameraBatch
    from ..io.images import read_image

    views = tuple(v for v in views if v < scene.num_views) or (0,)
    cams = CameraBatch.from_cameras([scene.cameras[v] for v in views], "cpu")
    sub = strands.subset(np.arange(min(max_strands, strands.num_strands))) if strands.num_strands else strands
    fig, ax = plt.subplots(1, len(views), figsize=(4 * len(views), 4))
    ax = np.atleast_1d(ax)
    with torch.no_grad():
        uv, _ = cams.project(torch.as_tensor(sub.points, dtype=torch.float32))
    for k, v in enumerate(views):
        ax[k].imshow(read_image(scene.image_paths[v]))
        if len(sub.points):
            ax[k].scatter(uv[k, :, 0], uv[k, :, 1], s=0.05, c="lime", alpha=0.4)
        ax[k].set_title(f"view {scene.names[v]}: {strands.num_strands} strands")
        ax[k].axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def build_inputs(scene, coarse_dir, surface_dir, masks_dir, head, verts, f_hair, vae, cfg, scene_to_metres: float,
                 unit: float, dev):
    """The FineInputs and StrandDecoder of one subject (roots, scalp mask, S, render loss)."""
    import torch

    from ..fine.config import uses_render
    from ..fine.decode import StrandDecoder, sample_scalp_roots
    from ..fine.trainer import FineInputs
    from ..prior.textures import scalp_grid_full

    roots = sample_scalp_roots(head, verts, cfg.num_roots, seed=cfg.seed).to(dev)
    decoder = StrandDecoder(vae, roots, compile=cfg.compile_decoder)
    mask = torch.as_tensor(scalp_grid_full(head, verts, cfg.texture_resolution).mask, device=dev)
    surface = torch.as_tensor(load_surface_points(surface_dir), device=dev)
    render_loss, render_modules = None, []
    if uses_render(cfg):
        from ..fine.render_loss import build_render_loss

        from ..fine.render_loss import hair_mask_dir

        log.info("fine: render-loss hair masks (mask_source %r) from %s", cfg.mask_source,
                 hair_mask_dir(cfg, masks_dir, coarse_dir)[0])
        render_loss, render_modules = build_render_loss(scene, masks_dir, coarse_dir, cfg, scene_to_metres, dev)
    max_length = None
    if cfg.losses.length:
        from ..fine.losses import plausible_max_length

        max_length = plausible_max_length(f_hair, roots.points.cpu().numpy(), cfg.max_length_factor, cfg.extent_quantile)
        log.info("fine: L_len's l_max %.4f m (%.2f x the %.2f-quantile extent of f_hair from the scalp)", max_length,
                 cfg.max_length_factor, cfg.extent_quantile)
    return FineInputs(f_hair, surface, roots, mask, unit, render_loss, render_modules, max_length), decoder


def orient_weight(cfg, method: str, coarse_dir: Path):
    """``cfg`` with w_orient scaled by Stage I's beta reliability (``cfg.losses.orient_scale``), and a
    record of what was read (hairlib.fine.reliability). Baselines and fits without L_orient: unchanged."""
    from ..fine.config import BASELINES
    from ..fine.reliability import CHANCE_DIR, orientation_reliability, read_coarse_metrics, scaled_orient_weight

    L = cfg.losses
    info: dict = {"orient_scale": L.orient_scale, "w_orient_config": L.w_orient, "w_orient": L.w_orient}
    if method in BASELINES or not L.orient or L.orient_scale == "fixed":
        return cfg, info
    coarse_metrics = read_coarse_metrics(coarse_dir)
    rho, read = orientation_reliability(coarse_metrics)
    info.update(read, rho=rho)
    if rho is None:
        log.warning("fine: %s has no L_dir curve (backend %r): w_orient kept at %g", coarse_dir / "metrics.json",
                    coarse_metrics.get("backend"), L.w_orient)
        return cfg, info
    w = scaled_orient_weight(L.w_orient, rho, L.orient_rho_full)
    info["w_orient"] = w
    log.info("fine: Stage I's L_dir %.3f rad (chance %.3f): beta reliability %.3f -> w_orient %g (configured %g)",
             read["mean_dir_rad"], CHANCE_DIR, rho, w, L.w_orient)
    # the resolved config reproduces the run as is: the scaled weight, fixed
    return dataclasses.replace(cfg, losses=dataclasses.replace(L, w_orient=w, orient_scale="fixed")), info


def fine(scene_dir: str | Path, coarse_dir: str | Path, surface_dir: str | Path, head_dir: str | Path,
         vae_pt: str | Path, diffusion_pt: str | Path | None, out_dir: str | Path, *, method: str, cfg=None,
         profile: str = "preview", device: str = "auto", masks_dir: str | Path | None = None,
         threads: int | None = None) -> Path:
    """Rule ``fine``: fit (or, for a baseline, build) the strands of one subject with ``method``.

    Args:
        cfg: the resolved :class:`hairlib.fine.config.FineConfig` (default: ``profile``'s); the method's
            loss switches are applied on top.
        masks_dir: ``results/{subject}/masks``: the render loss's hair masks when ``cfg.mask_source`` is
            "input" (default); with "refined" they are Stage I's ``coarse_dir/masks_refined/hair/NNN.png``
            (rule coarse, ``coarse.write_refined_masks``) and ``masks_dir`` is not read.
        threads: torch CPU threads (the rule's ``threads``); None leaves torch's setting.
    Writes ``out_dir``: strands.{hair,ply,usdc}, config.json, metrics.json, curves.csv, renders/,
    checkpoints/ (the last checkpoint; the resumable run lives in ``fine/runs/<method>-<key>/``).
    """
    import torch

    from ..coarse.grids import load_grid
    from ..device import resolve_device
    from ..fine.config import BASELINES, PROFILES, method_config
    from ..geometry.rays import bounding_sphere
    from ..head import scene_to_metres
    from ..io.scene import load_scene
    from ..prior.textures import scalp_grid_full
    from ..prior.vae import load_strand_vae
    from ..stage_config import write_config

    t0 = time.perf_counter()
    cfg = method_config(cfg if cfg is not None else PROFILES[profile], method)
    cfg, orient_info = orient_weight(cfg, method, Path(coarse_dir))
    dev = resolve_device(device)
    if threads is not None:
        torch.set_num_threads(max(1, int(threads)))
    scene_dir, coarse_dir, head_dir, out_dir = Path(scene_dir), Path(coarse_dir), Path(head_dir), Path(out_dir)
    scene = load_scene(scene_dir)
    f = scene_to_metres(head_dir)
    unit = float(bounding_sphere(scene.scale_mat)[1]) * f
    from ..fine.decode import load_fitted_head
    from ..fine.export import cut_for_export, decode_texture_strands, strand_stats, texel_roots, write_strand_files

    head, verts = load_fitted_head(head_dir)
    f_hair = load_grid(coarse_dir / "hair_sdf.npz", dev)
    f_bust = load_grid(coarse_dir / "bust_sdf.npz", dev)
    if f_hair.orientation is None:
        raise ValueError(f"{coarse_dir / 'hair_sdf.npz'}: lacks the orientation field beta (key 'orientation')")
    vae = load_strand_vae(vae_pt, dev)
    needs_prior = method == "prior_sample" or (method not in BASELINES and cfg.losses.prior)
    D = None
    if needs_prior:
        if diffusion_pt is None or not Path(diffusion_pt).is_file():
            raise ValueError(f"fine method {method!r} needs the diffusion prior; {diffusion_pt} is missing")
        from ..prior.train_diffusion import load_diffusion

        D = load_diffusion(diffusion_pt, dev)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.tmp-", dir=out_dir.parent))
    try:
        (tmp / "renders").mkdir()
        (tmp / "checkpoints").mkdir()
        summary: dict = {}
        ex_roots = texel_roots(head, verts, cfg.texture_resolution)
        if method == "prior_sample":
            from ..fine.baselines import prior_sample

            world = prior_sample(D, vae, head, verts, min(cfg.export_strands, len(ex_roots.points)), seed=cfg.seed)
            arr = world.as_array()
            (tmp / "curves.csv").write_text("step\n")
        elif method == "field_trace":
            from ..fine.baselines import field_trace

            n = len(ex_roots.points)
            if n > cfg.export_strands:
                ex_roots = ex_roots.subset(torch.as_tensor(np.sort(np.random.default_rng(cfg.seed).choice(
                    n, cfg.export_strands, replace=False))))
            arr = field_trace(ex_roots, f_hair, num_points=int(vae.num_points)).as_array()
            (tmp / "curves.csv").write_text("step\n")
        else:
            from ..fine.trainer import train_fine

            inputs, decoder = build_inputs(scene, coarse_dir, surface_dir, masks_dir, head, verts, f_hair, vae, cfg,
                                           f, unit, dev)
            key = _run_key(cfg, method, _training_files(scene_dir, coarse_dir, surface_dir, head_dir, masks_dir,
                                                        vae_pt, diffusion_pt, cfg))
            run = out_dir.parent / "runs" / f"{method}-{key}"
            model, summary = train_fine(inputs, decoder, cfg, run, D=D, device=dev)
            with torch.no_grad():
                Zg, _ = model.textures()
                arr = decode_texture_strands(Zg, decoder, ex_roots, cfg.export_strands, cfg.seed).cpu().numpy()
            shutil.copy2(run / "curves.csv", tmp / "curves.csv")
            if (run / "curves.png").is_file():
                shutil.copy2(run / "curves.png", tmp / "renders" / "curves.png")
            last = sorted((run / "checkpoints").glob("ckpt_step*.pt"), key=lambda p: int(p.stem[9:]))
            if last:
                shutil.copy2(last[-1], tmp / "checkpoints" / last[-1].name)
        try:
            strands, length_info = cut_for_export(arr, f_bust, f_hair, ex_roots.points.cpu().numpy(), cfg)
        except ValueError as exc:
            raise ValueError(f"fine method {method!r}: {exc}") from exc
        if length_info:
            log.info("fine %s: %d of %d strands cut at the plausible maximum length %.4f m", method,
                     length_info["strands_cut_at_max_length"], strands.num_strands, length_info["export_max_length_m"])
        write_strand_files(tmp, strands)
        scalp_pts = scalp_grid_full(head, verts, 256).points
        stats = {**strand_stats(strands, f_bust, scalp_pts[np.isfinite(scalp_pts[..., 0])]), **length_info}
        _preview(tmp / "renders" / "strands_on_views.png", strands, scene)
        write_config(cfg, tmp / "config.json")
        metrics = {"method": method, "unit_m": unit, "device": str(dev), "mask_source": cfg.mask_source,
                   "orient_weight": orient_info,
                   "training": summary, "strands": stats,
                   "seconds": round(time.perf_counter() - t0, 2)}
        (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        out_dir.mkdir(parents=True, exist_ok=True)
        for item in sorted(tmp.iterdir(), key=lambda p: p.name == "strands.hair"):  # strands.hair last
            dst = out_dir / item.name
            if dst.is_dir():
                shutil.rmtree(dst)
            item.replace(dst)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    log.info("fine %s: %d strands in %s (%.1f s)", method, stats.get("num_strands", 0), out_dir, time.perf_counter() - t0)
    return out_dir
