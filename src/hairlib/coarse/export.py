"""Stage I outputs: SDF grids (the contract of :mod:`hairlib.coarse.grids`, world frame, metres),
marching-cubes meshes, validation renders and held-out mask IoU.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import torch

from hairlib.geometry.rays import pixel_rays

from .config import CoarseConfig
from .data import CoarseData
from .fields_base import CoarseFields
from .grids import save_grid
from .losses import projected_angle
from .renderer import render_image_rays
from .sampler import sphere_trace

log = logging.getLogger("hairlib.coarse")


@torch.no_grad()
def sample_fields(fields: CoarseFields, res: int, chunk: int = 65536) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """f_hair, f_bust (res, res, res) and unit beta (res, res, res, 3) over [-1, 1]^3 (unit frame, i along x)."""
    fields.prepare()
    dev = next(fields.parameters()).device
    a = torch.linspace(-1, 1, res, device=dev)
    X = torch.stack(torch.meshgrid(a, a, a, indexing="ij"), -1).reshape(-1, 3)
    sh, sb, be = [], [], []
    for s in range(0, X.shape[0], chunk):
        h, b = fields.sdf(X[s:s + chunk])
        sh.append(h)
        sb.append(b)
        be.append(fields.beta_at(X[s:s + chunk]))
    beta = torch.cat(be)
    beta = beta / beta.norm(dim=-1, keepdim=True).clamp_min(1e-8)
    shp = (res, res, res)
    return (torch.cat(sh).reshape(shp).cpu().numpy(), torch.cat(sb).reshape(shp).cpu().numpy(),
            beta.reshape(*shp, 3).cpu().numpy())


def marching_cubes_mesh(sdf: np.ndarray, bbox_min: np.ndarray, bbox_max: np.ndarray):
    """Zero level set of a grid (world frame, metres; negative inside) as a trimesh.Trimesh, faces wound
    so that normals point out of the volume (skimage's 'descent' winding, as
    :func:`hairlib.surface.isosurface.sdf_mesh`), or None when there is none."""
    import trimesh
    from skimage.measure import marching_cubes

    if not (sdf.min() < 0 < sdf.max()):
        return None
    spacing = (np.asarray(bbox_max, np.float64) - bbox_min) / (np.array(sdf.shape) - 1)
    v, f, _, _ = marching_cubes(sdf, level=0.0, spacing=tuple(float(s) for s in spacing), gradient_direction="descent")
    return trimesh.Trimesh(v + bbox_min, f, process=False)


def domain_mask(data: CoarseData, cfg: CoarseConfig, res: int) -> np.ndarray:
    """(res, res, res) bool over [-1, 1]^3 (unit frame, i along x): inside the unit sphere and, with
    ``cfg.carve``, the visual hull: the points training can query (:func:`hairlib.coarse.trainer.ray_bounds`)."""
    from .trainer import lookup_bool

    a = torch.linspace(-1, 1, res)
    X = torch.stack(torch.meshgrid(a, a, a, indexing="ij"), -1).reshape(-1, 3)
    inside = X.norm(dim=-1) <= 1.0
    if cfg.carve:
        inside &= lookup_bool(data.hull.cpu(), X)
    return inside.reshape(res, res, res).numpy()


def clean_grids(sh: np.ndarray, sb: np.ndarray, data: CoarseData, cfg: CoarseConfig) -> tuple[np.ndarray, np.ndarray, dict]:
    """Stage I's export clean-up (:mod:`hairlib.coarse.cleanup`) of f_hair, f_bust (res^3, unit frame)."""
    from .cleanup import keep_components, restrict_to_domain

    margin = 2.0 / (sh.shape[0] - 1)  # one voxel, unit frame
    info: dict = {}
    if cfg.export_domain:
        inside = domain_mask(data, cfg, sh.shape[0])
        sh, nh = restrict_to_domain(sh, inside, margin)
        if data.head_sdf is not None:
            # bust_init "head": where no ray reaches, f_bust is its prior, the fitted head mesh's SDF
            res = sb.shape[0]
            prior = torch.nn.functional.interpolate(data.head_sdf.detach().float().cpu()[None, None], size=(res,) * 3,
                                                    mode="trilinear", align_corners=True)[0, 0].numpy()
            nb = int((~inside & (sb < 0)).sum())
            sb = np.where(inside, sb, prior).astype(np.float32)
            info["bust_outside_domain"] = "head prior"
        else:
            sb, nb = restrict_to_domain(sb, inside, margin)
            info["bust_outside_domain"] = "empty"
        info["outside_domain_voxels"] = {"hair": nh, "bust": nb}
    sh, ih = keep_components(sh, cfg.min_component_hair, margin)
    sb, ib = keep_components(sb, cfg.min_component_bust, margin)
    info["components"] = {"hair": ih, "bust": ib}
    log.info("coarse: export clean-up: removed %d / %d interior voxels of f_hair (%d of %d components kept), "
             "%d / %d of f_bust (%d of %d)", ih["removed_voxels"], ih["interior_voxels"], ih["kept"], ih["components"],
             ib["removed_voxels"], ib["interior_voxels"], ib["kept"], ib["components"])
    return sh, sb, info


def extend_bust_to_head(sdf: np.ndarray, lo: np.ndarray, hi: np.ndarray, mesh,
                        pad_voxels: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Grow a bust grid to hold ``mesh``'s box, keeping its voxel size (``CoarseConfig.bust_extent: head``).

    Args:
        sdf: (Nx, Ny, Nz) f_bust, metres (negative inside), sampled over [lo, hi] (world, metres).
        lo, hi: (3,) the grid's corners.
        mesh: the fitted head mesh (trimesh.Trimesh, world frame, metres).
        pad_voxels: voxels of room kept around the mesh's box.
    Returns:
        the grown grid, its corners (lo', hi'), and ``{"grown_voxels": {axis: [below, above]}, "new_points"}``.
        The old samples are kept as they are (the grown grid holds them at the same points); every new
        sample is the mesh's signed distance (:func:`hairlib.coarse.data.mesh_signed_distance`).
    """
    from .data import mesh_signed_distance

    sdf = np.asarray(sdf, np.float32)
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    n = np.array(sdf.shape)
    voxel = (hi - lo) / (n - 1)
    mlo, mhi = np.asarray(mesh.bounds[0]) - pad_voxels * voxel, np.asarray(mesh.bounds[1]) + pad_voxels * voxel
    below = np.ceil(np.maximum(lo - mlo, 0) / voxel - 1e-9).astype(int)
    above = np.ceil(np.maximum(mhi - hi, 0) / voxel - 1e-9).astype(int)
    lo2, hi2 = lo - below * voxel, hi + above * voxel
    shape = tuple(int(v) for v in n + below + above)
    out = np.empty(shape, np.float32)
    old = np.zeros(shape, bool)
    sl = tuple(slice(int(b), int(b + k)) for b, k in zip(below, n))
    old[sl] = True
    out[sl] = sdf
    new = ~old
    if new.any():
        idx = np.nonzero(new)
        X = lo2 + np.stack(idx, -1) * voxel
        out[idx] = mesh_signed_distance(mesh, X, float(voxel.min()))
    info = {"grown_voxels": {ax: [int(b), int(a)] for ax, b, a in zip("xyz", below, above)}, "new_points": int(new.sum())}
    return out, lo2, hi2, info


def export_fields(fields: CoarseFields, data: CoarseData, cfg: CoarseConfig, out_dir: Path) -> dict:
    """Write hair_sdf.npz (with ``orientation``), bust_sdf.npz, hair.ply, bust.ply into ``out_dir``,
    after the clean-up of :func:`clean_grids` and, with ``cfg.bust_extent`` 'head', f_bust grown to hold
    the fitted head mesh (:func:`extend_bust_to_head`)."""
    from .cleanup import keep_components

    sh, sb, beta = sample_fields(fields, cfg.export_resolution)
    sh, sb, cleanup = clean_grids(sh, sb, data, cfg)
    r, c = data.radius, data.centre
    lo, hi = c - r, c + r
    sb, lo_b, hi_b = sb * r, lo, hi
    if cfg.bust_extent == "head":
        if data.head_mesh is None:
            raise ValueError("coarse: config key 'coarse.bust_extent' is 'head' but no head mesh was loaded")
        t0 = time.perf_counter()
        sb, lo_b, hi_b, ext = extend_bust_to_head(sb, lo, hi, data.head_mesh)
        sb, comp = keep_components(sb, cfg.min_component_bust, float(((hi - lo) / (cfg.export_resolution - 1)).min()))
        cleanup["bust_extent"] = {**ext, "components": comp, "seconds": round(time.perf_counter() - t0, 2)}
        log.info("coarse: f_bust grown to the head mesh's box by %s voxels (%d new samples, %.1f s)",
                 ext["grown_voxels"], ext["new_points"], time.perf_counter() - t0)
    save_grid(out_dir / "hair_sdf.npz", sh * r, lo, hi, orientation=beta)
    save_grid(out_dir / "bust_sdf.npz", sb, lo_b, hi_b)
    info: dict = {"cleanup": cleanup}
    for name, g, a, b in (("hair", sh * r, lo, hi), ("bust", sb, lo_b, hi_b)):
        mesh = marching_cubes_mesh(g, a, b)
        if mesh is None:
            raise ValueError(f"coarse: the {name} SDF has no zero level set inside the bounding sphere "
                             f"(min {g.min():.4g} m, max {g.max():.4g} m): training failed")
        tmp = out_dir / f".{name}.tmp.ply"
        mesh.export(tmp)
        tmp.replace(out_dir / f"{name}.ply")
        info[f"{name}_mesh_vertices"] = int(len(mesh.vertices))
        info[f"{name}_volume_m3"] = float(abs(mesh.volume)) if mesh.is_watertight else None
    return info


@torch.no_grad()
def render_view(fields: CoarseFields, data: CoarseData, cfg: CoarseConfig, v: int, cams=None,
                stride: int = 1) -> dict[str, np.ndarray]:
    """Render view ``v`` (index into data) every ``stride`` pixels: ``rgb`` (H', W', 3), ``hair``,
    ``bust``, ``person`` (H', W'), ``normal`` (H', W', 3) world-frame unit normals, ``angle`` (H', W')
    projected beta at the sphere-traced hair surface (ANGLE_CONVENTION; NaN off the hair)."""
    from .trainer import ray_bounds

    cams = data.cams if cams is None else cams
    uv = cams.pixel_grid(v, stride)
    Hs, Ws = uv.shape[:2]
    uv = uv.reshape(-1, 2)
    view = torch.full((uv.shape[0],), v, dtype=torch.long, device=uv.device)
    o, d = pixel_rays(cams, view, uv)
    near, far, hit = ray_bounds(data, o, d)
    out = render_image_rays(fields, o, d, near, far, hit, cfg.chunk, n_samples=cfg.n_samples,
                            n_importance=cfg.n_importance, up_sample_steps=cfg.up_sample_steps, cos_ratio=1.0)
    angle = torch.full((uv.shape[0],), float("nan"), device=uv.device)
    sel = hit & (out["hair"] > 0.5)
    if bool(sel.any()):
        x, ok = sphere_trace(lambda p: fields.sdf(p)[0], o[sel], d[sel], near[sel], far[sel], cfg.sphere_trace_steps)
        a = projected_angle(cams, view[sel], x, fields.beta_at(x))
        angle[torch.nonzero(sel).flatten()[ok]] = a[ok]
    n = out["normal"]
    n = n / n.norm(dim=-1, keepdim=True).clamp_min(1e-8)
    res = {k: out[k].reshape(Hs, Ws, -1).squeeze(-1).cpu().numpy() for k in ("rgb", "hair", "bust", "person")}
    res["normal"] = n.reshape(Hs, Ws, 3).cpu().numpy()
    res["angle"] = angle.reshape(Hs, Ws).cpu().numpy()
    res["in_bounds"] = hit.reshape(Hs, Ws).cpu().numpy()
    return res


def mask_iou(pred: np.ndarray, target: np.ndarray) -> float:
    """IoU of pred > 0.5 and target > 0.5 (NaN when both are empty)."""
    p, t = pred > 0.5, target > 0.5
    union = np.logical_or(p, t).sum()
    return float(np.logical_and(p, t).sum() / union) if union else float("nan")


def validation(fields: CoarseFields, data: CoarseData, cfg: CoarseConfig, out_dir: Path | None,
               views: list[int] | None = None) -> dict:
    """Render the held-out views (training views when none are held out), write ``renders/NNN.png``
    (top: input RGB, hair, bust, Gabor orientation; bottom: the same rendered, plus normals) when
    ``out_dir`` is given, and return per-view and mean hair / bust IoU."""
    from hairlib.io.images import write_image
    from hairlib.preprocess.orientation import OrientationMap, orientation_preview

    views = list(views if views is not None else (data.val or data.train[:2]))
    s = cfg.render_stride
    per: dict[str, dict[str, float]] = {}
    for v in views:
        r = render_view(fields, data, cfg, v, stride=s)
        gt = {k: getattr(data, k)[v, ::s, ::s].cpu().numpy() for k in ("rgb", "hair", "bust", "person", "angle", "conf")}
        ib = r["in_bounds"]
        per[data.names[v]] = {"hair_iou": mask_iou(r["hair"], gt["hair"]), "bust_iou": mask_iou(r["bust"], gt["bust"]),
                              "person_iou": mask_iou(r["person"], gt["person"]),
                              # the same over the pixels whose rays cross the reconstructed volume (the
                              # bounding sphere and the visual hull): what Stage I can reconstruct at all
                              "hair_iou_in_bounds": mask_iou(r["hair"][ib], gt["hair"][ib]),
                              "bust_iou_in_bounds": mask_iou(r["bust"][ib], gt["bust"][ib]),
                              "bust_share_in_bounds": float((gt["bust"][ib] > 0.5).sum() / max((gt["bust"] > 0.5).sum(), 1)),
                              "hair_share_in_bounds": float((gt["hair"][ib] > 0.5).sum() / max((gt["hair"] > 0.5).sum(), 1))}
        if out_dir is None:
            continue
        grey = lambda m: np.repeat((np.clip(m, 0, 1) * 255).astype(np.uint8)[..., None], 3, -1)  # noqa: E731
        g_or = orientation_preview(OrientationMap(gt["angle"], np.zeros_like(gt["angle"]), gt["conf"]), gt["hair"])
        has = np.isfinite(r["angle"])
        p_or = orientation_preview(OrientationMap(np.where(has, r["angle"], 0), np.zeros_like(r["angle"]),
                                                  has.astype(np.float32)), has.astype(np.float32), conf_scale=1.0)
        nrm = ((r["normal"] * 0.5 + 0.5) * 255 * (r["person"][..., None] > 0.5)).astype(np.uint8)
        top = np.concatenate([(gt["rgb"] * 255).astype(np.uint8), grey(gt["hair"]), grey(gt["bust"]), g_or,
                              np.zeros_like(nrm)], 1)
        bot = np.concatenate([(np.clip(r["rgb"], 0, 1) * 255).astype(np.uint8), grey(r["hair"]), grey(r["bust"]),
                              p_or, nrm], 1)
        path = out_dir / "renders" / f"{data.names[v]}.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_image(path, np.concatenate([top, bot], 0))
    mean = lambda k: float(np.nanmean([p[k] for p in per.values()])) if per else float("nan")  # noqa: E731
    return {"views": per, "hair_iou": mean("hair_iou"), "bust_iou": mean("bust_iou"), "person_iou": mean("person_iou"),
            "hair_iou_in_bounds": mean("hair_iou_in_bounds"), "bust_iou_in_bounds": mean("bust_iou_in_bounds"),
            "on": "held-out views" if data.val else "training views (none held out)"}
