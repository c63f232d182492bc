"""The ``oracle`` coarse backend: Stage I's contract outputs built from a synthetic subject's ground truth.

It gives Stage II its inputs without a trained Stage I, isolates Stage II's own error, and is the
upper-bound row of the ablation table (issue #16). From ``scene/gt/``:

* f_hair (``hair_sdf.npz``): distance to the GT strand polylines minus a radius ``strand_radius``
  (metres), on a grid over the strands' bounding box plus a margin; ``orientation`` beta: the unit
  tangent of the GT strand point nearest to each sample (undirected);
* f_bust (``bust_sdf.npz``): signed distance to the GT bust mesh (negative inside; the sign is the
  side of the nearest face, so an open bust -- no bottom cap -- gets a consistent sign near it);
* ``hair.ply`` and ``bust.ply``: marching-cubes meshes of the two grids (metres);
* ``config.json``, ``metrics.json``, ``renders/`` (slice previews), ``checkpoints/`` (empty: no training).

Distances come from a KD-tree over strand points resampled every ``point_spacing`` metres, so f_hair
overestimates the distance to a segment by at most spacing^2 / (8 d), far below a voxel.

:func:`write_visible_surface` writes a ``surface/`` folder (``points.npz``, ``visible_hair.ply``,
``scalp.obj``) from the GT strand points seen in at least ``min_views`` GT depth maps: the oracle
counterpart of the surface rule, for tests and oracle runs.
"""

from __future__ import annotations

import json
import logging
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from .grids import load_grid, save_grid

log = logging.getLogger("hairlib")


@dataclass(frozen=True)
class OracleConfig:
    """Sizes of the oracle backend (metres)."""

    resolution: int = 128
    """samples along the longest side of each grid (the others scaled to keep cubic voxels)."""
    strand_radius: float = 0.004
    """f_hair = distance to the nearest GT strand minus this radius, metres (the hair volume's thickness;
    raised to half a voxel diagonal on coarse grids, see :func:`effective_radius`)."""
    margin: float = 0.02
    """margin around the strands' (bust's) bounding box, metres."""
    point_spacing: float = 0.001
    """strands are resampled to points this far apart before the distance query, metres."""
    bust_samples: int = 400_000
    """surface samples of the bust mesh for its distance query."""
    workers: int = 2
    """KD-tree query threads."""

    def validate(self) -> None:
        if not 8 <= self.resolution <= 1024:
            raise ValueError(f"config key 'coarse.oracle.resolution': {self.resolution} not in [8, 1024]")
        for k in ("strand_radius", "margin", "point_spacing"):
            if getattr(self, k) < 0 or (k == "point_spacing" and getattr(self, k) == 0):
                raise ValueError(f"config key 'coarse.oracle.{k}': {getattr(self, k)} must be positive")


PROFILES = {
    "test": OracleConfig(resolution=32, point_spacing=0.002, bust_samples=50_000),
    "preview": OracleConfig(),
    "paper": OracleConfig(resolution=256, point_spacing=0.0005, bust_samples=2_000_000),
}


def as_oracle_config(cfg) -> OracleConfig:
    """An OracleConfig from None (preview), an OracleConfig, or Stage I's CoarseConfig (its
    ``export_resolution`` becomes the grid resolution)."""
    if cfg is None:
        return PROFILES["preview"]
    if isinstance(cfg, OracleConfig):
        return cfg
    res = getattr(cfg, "export_resolution", None)
    if res is None:
        raise ValueError(f"coarse/oracle.py: cannot build an OracleConfig from {type(cfg).__name__}")
    return OracleConfig(resolution=int(res))


def _grid_axes(lo: np.ndarray, hi: np.ndarray, resolution: int) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Cubic-voxel axes over [lo, hi]: the longest side gets ``resolution`` samples."""
    size = hi - lo
    h = float(size.max()) / (resolution - 1)
    n = np.maximum(np.ceil(size / h).astype(int) + 1, 2)
    hi2 = lo + (n - 1) * h
    return lo, hi2, [np.linspace(lo[a], hi2[a], n[a]) for a in range(3)]


def _dense_strand_points(strands, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``spacing`` metres along every strand (plus each strand's end) and the unit
    tangent of the segment each lies on: (P, 3) x 2 (vectorised over all segments)."""
    P = np.asarray(strands.points, np.float64)
    counts = np.asarray(strands.counts)
    ends = np.cumsum(counts) - 1
    if len(P) < 2:
        raise ValueError("coarse/oracle.py: the ground-truth strands have no segment")
    valid = np.ones(len(P) - 1, bool)
    valid[ends[ends < len(P) - 1]] = False  # no segment from one strand's end to the next root
    seg = np.diff(P, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    valid &= seg_len > 1e-12
    a, seg, seg_len = P[:-1][valid], seg[valid], seg_len[valid]
    if len(seg) == 0:
        raise ValueError("coarse/oracle.py: the ground-truth strands have no segment")
    tan = seg / seg_len[:, None]
    k = np.maximum(np.ceil(seg_len / spacing).astype(np.int64), 1)
    idx = np.repeat(np.arange(len(seg)), k)
    t = (np.arange(int(k.sum())) - np.repeat(np.cumsum(k) - k, k)) / k[idx]
    # each strand's end point, with the tangent of the segment before it
    last = ends[counts >= 2] - 1
    last = last[valid[last]]
    d_last = P[last + 1] - P[last]
    return (np.concatenate([a[idx] + t[:, None] * seg[idx], P[last + 1]]),
            np.concatenate([tan[idx], d_last / np.linalg.norm(d_last, axis=1, keepdims=True)]))


def effective_radius(cfg: OracleConfig, lo: np.ndarray, hi: np.ndarray) -> float:
    """The radius subtracted from the distance: ``strand_radius``, raised to half a voxel diagonal
    (0.87 voxel) so that every GT strand point stays inside the trilinearly interpolated f_hair (all
    eight corners of its voxel then lie within the radius of it)."""
    voxel = float((hi - lo).max()) / (cfg.resolution - 1)
    return max(float(cfg.strand_radius), 0.87 * voxel)


def hair_field(strands, cfg: OracleConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """f_hair and beta of a StrandSet (world, metres): sdf (Nx, Ny, Nz), orientation (..., 3), bbox_min, bbox_max."""
    pts, tans = _dense_strand_points(strands, cfg.point_spacing)
    lo, hi, axes = _grid_axes(pts.min(0) - cfg.margin - cfg.strand_radius,
                              pts.max(0) + cfg.margin + cfg.strand_radius, cfg.resolution)
    X = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    d, i = cKDTree(pts).query(X, workers=cfg.workers)
    sdf = (d - effective_radius(cfg, lo, hi)).reshape(tuple(len(a) for a in axes)).astype(np.float32)
    beta = tans[i].reshape(sdf.shape + (3,)).astype(np.float32)
    return sdf, beta, lo, hi


def bust_field(mesh, cfg: OracleConfig, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Signed distance grid of a trimesh (world, metres; negative inside): sdf, bbox_min, bbox_max."""
    import trimesh

    samples, face = trimesh.sample.sample_surface(mesh, int(cfg.bust_samples), seed=seed)
    normals = np.asarray(mesh.face_normals)[face]
    v = np.asarray(mesh.vertices)
    lo, hi, axes = _grid_axes(v.min(0) - cfg.margin, v.max(0) + cfg.margin, cfg.resolution)
    X = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    d, i = cKDTree(samples).query(X, workers=cfg.workers)
    side = np.einsum("nc,nc->n", X - samples[i], normals[i])
    sdf = np.where(side < 0, -d, d).reshape(tuple(len(a) for a in axes)).astype(np.float32)
    return sdf, lo, hi


def marching_cubes_mesh(sdf: np.ndarray, lo: np.ndarray, hi: np.ndarray, level: float = 0.0):
    """Zero level set of a grid as (vertices (V, 3) world metres, faces (F, 3)); ValueError if empty."""
    from skimage.measure import marching_cubes

    if not (sdf.min() < level < sdf.max()):
        raise ValueError(f"coarse/oracle.py: the grid has no zero crossing (range {sdf.min():.4g}..{sdf.max():.4g})")
    spacing = (hi - lo) / (np.array(sdf.shape) - 1)
    v, f, _, _ = marching_cubes(sdf, level=level, spacing=tuple(spacing))
    return v + lo, f.astype(np.int64)


def _write_ply(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    import trimesh

    tmp = path.with_name(path.stem + ".tmp.ply")
    trimesh.Trimesh(vertices, faces, process=False).export(tmp)
    tmp.replace(path)


def _slice_preview(path: Path, sdf: np.ndarray, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(9, 3))
    for a in range(3):
        sl = np.take(sdf, sdf.shape[a] // 2, axis=a)
        ax[a].imshow(sl.T, origin="lower", cmap="RdBu", vmin=-0.02, vmax=0.02)
        ax[a].contour(sl.T, levels=[0], colors="k", linewidths=0.5)
        ax[a].set_title(f"{title}: mid slice {'xyz'[a]}")
        ax[a].axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def build_oracle(scene_dir: str | Path, head_dir: str | Path | None, out_dir: str | Path,
                 cfg: OracleConfig | None = None) -> Path:
    """Write Stage I's output folder (module docstring) for a scene with ground truth.

    Args:
        scene_dir: scene folder with ``gt/strands.*`` and ``gt/bust.obj`` (metres, world frame).
        head_dir: the head fit folder (only its ``transform.json`` is checked: the oracle needs a
            metric scene, scene_to_metres = 1); None skips the check.
        out_dir: ``results/{subject}/coarse/``, written atomically.
        cfg: sizes; default the preview profile.
    Raises:
        ValueError: a scene without ground truth, or a non-metric scene.
    """
    import time

    from hairlib.io.meshes import read_mesh
    from hairlib.io.scene import load_scene
    from hairlib.io.strands import read_strands
    from hairlib.pipeline.common import atomic_output_dir
    from hairlib.stage_config import write_config

    cfg = as_oracle_config(cfg)
    cfg.validate()
    scene = load_scene(scene_dir)
    if scene.gt_strands is None or scene.gt_bust is None:
        raise ValueError(f"{scene_dir}: coarse backend 'oracle' needs scene/gt/strands.* and gt/bust.obj "
                         f"(synthetic subjects only); found strands={scene.gt_strands}, bust={scene.gt_bust}")
    if head_dir is not None:
        from hairlib.head import scene_to_metres

        f = scene_to_metres(head_dir)
        if abs(f - 1.0) > 1e-6:
            raise ValueError(f"{head_dir}/transform.json: scene_to_metres = {f}; the oracle backend needs a metric scene")
    t0 = time.perf_counter()
    strands = read_strands(scene.gt_strands)
    sdf_h, beta, lo_h, hi_h = hair_field(strands, cfg)
    bust = read_mesh(scene.gt_bust)
    sdf_b, lo_b, hi_b = bust_field(bust, cfg)
    with atomic_output_dir(out_dir) as tmp:
        save_grid(tmp / "hair_sdf.npz", sdf_h, lo_h, hi_h, beta)
        save_grid(tmp / "bust_sdf.npz", sdf_b, lo_b, hi_b)
        vh, fh = marching_cubes_mesh(sdf_h, lo_h, hi_h)
        vb, fb = marching_cubes_mesh(sdf_b, lo_b, hi_b)
        _write_ply(tmp / "hair.ply", vh, fh)
        _write_ply(tmp / "bust.ply", vb, fb)
        (tmp / "renders").mkdir()
        (tmp / "checkpoints").mkdir()
        _slice_preview(tmp / "renders" / "hair_sdf_slices.png", sdf_h, "f_hair")
        _slice_preview(tmp / "renders" / "bust_sdf_slices.png", sdf_b, "f_bust")
        write_config(cfg, tmp / "config.json")
        # check: GT strand points are inside f_hair by construction; how many lie inside f_bust
        import torch

        gh, gb = load_grid(tmp / "hair_sdf.npz"), load_grid(tmp / "bust_sdf.npz")
        gt_pts = torch.as_tensor(strands.points[:: max(1, len(strands.points) // 200_000)], dtype=torch.float32)
        metrics = {
            "backend": "oracle",
            "hair_grid": list(sdf_h.shape), "strand_radius_m": effective_radius(cfg, lo_h, hi_h), "hair_voxel_m": float((hi_h - lo_h).max() / (max(sdf_h.shape) - 1)),
            "bust_grid": list(sdf_b.shape), "bust_voxel_m": float((hi_b - lo_b).max() / (max(sdf_b.shape) - 1)),
            "hair_inside_fraction_of_gt_points": float((gh.query(gt_pts) < 0).float().mean()),
            "gt_points_inside_bust_fraction": float((gb.query(gt_pts) < -0.002).float().mean()),
            "hair_mesh_vertices": int(len(vh)), "bust_mesh_vertices": int(len(vb)),
            "seconds": round(time.perf_counter() - t0, 2),
        }
        (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    log.info("oracle coarse outputs in %s: %s", out_dir, metrics)
    return Path(out_dir)


def visible_gt_points(scene, strands, min_views: int = 2, depth_tol: float = 0.005,
                      max_points: int = 500_000) -> np.ndarray:
    """GT strand points seen in at least ``min_views`` views (in front of the GT depth map within
    ``depth_tol`` metres): (K, 3) float64 world metres."""
    import torch

    from hairlib.geometry.cameras import CameraBatch

    pts = np.asarray(strands.points, np.float64)
    if len(pts) > max_points:
        pts = pts[np.random.default_rng(0).choice(len(pts), max_points, replace=False)]
    gt = Path(scene.root) / "gt" / "depth"
    cams = CameraBatch.from_cameras(scene.cameras, "cpu")
    X = torch.as_tensor(pts, dtype=torch.float32)[None]
    seen = np.zeros(len(pts), np.int64)
    with torch.no_grad():
        uv_all, z_all = cams.project(X.expand(len(scene.names), -1, -1))
    for k, name in enumerate(scene.names):
        f = gt / f"{name}.npz"
        if not f.is_file():
            raise ValueError(f"{f}: missing GT depth map (needed for the oracle visible surface)")
        depth = np.load(f)["depth"]
        uv, z = uv_all[k].numpy(), z_all[k].numpy()
        c, r = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
        ok = (c >= 0) & (r >= 0) & (c < depth.shape[1]) & (r < depth.shape[0]) & (z > 0)
        d = np.full(len(pts), np.inf)
        d[ok] = depth[r[ok], c[ok]]
        seen += (ok & (z <= d + depth_tol)).astype(np.int64)
    return pts[seen >= min_views]


def write_visible_surface(scene_dir: str | Path, coarse_dir: str | Path, head_dir: str | Path, out_dir: str | Path,
                          num_points: int = 10_000, min_views: int = 2, seed: int = 0) -> Path:
    """The oracle visible surface S: ``points.npz`` (``points`` (K, 3) float32 metres, ``normals``: the
    normalised gradient of f_hair), ``visible_hair.ply`` (the faces of ``coarse/hair.ply`` within 1 cm of
    a visible point), ``scalp.obj`` (copied from the head fit), config.json and metrics.json."""
    import torch
    import trimesh

    from hairlib.io.scene import load_scene
    from hairlib.io.strands import read_strands
    from hairlib.pipeline.common import atomic_output_dir

    scene = load_scene(scene_dir)
    if scene.gt_strands is None:
        raise ValueError(f"{scene_dir}: no gt/strands.* for the oracle visible surface")
    vis = visible_gt_points(scene, read_strands(scene.gt_strands), min_views=min_views)
    if len(vis) == 0:
        raise ValueError(f"{scene_dir}: no GT strand point is visible in {min_views} views")
    rng = np.random.default_rng(seed)
    pick = vis[rng.choice(len(vis), min(num_points, len(vis)), replace=False)]
    g = load_grid(Path(coarse_dir) / "hair_sdf.npz")
    p = torch.as_tensor(pick, dtype=torch.float32).requires_grad_(True)
    (grad,) = torch.autograd.grad(g.query(p).sum(), p)
    normals = (grad / grad.norm(dim=-1, keepdim=True).clamp_min(1e-9)).numpy()
    mesh = trimesh.load(Path(coarse_dir) / "hair.ply", process=False)
    near = cKDTree(vis).query(np.asarray(mesh.vertices), distance_upper_bound=0.01)[0] < 0.01
    faces = np.asarray(mesh.faces)[near[np.asarray(mesh.faces)].all(1)]
    with atomic_output_dir(out_dir) as tmp:
        np.savez_compressed(tmp / "points.npz", points=pick.astype(np.float32), normals=normals.astype(np.float32))
        _write_ply(tmp / "visible_hair.ply", np.asarray(mesh.vertices), faces)
        shutil.copy2(Path(head_dir) / "scalp.obj", tmp / "scalp.obj")
        (tmp / "config.json").write_text(json.dumps({"backend": "oracle", "num_points": num_points,
                                                     "min_views": min_views, "seed": seed}, indent=2) + "\n")
        (tmp / "metrics.json").write_text(json.dumps({"visible_gt_points": int(len(vis)), "points": int(len(pick)),
                                                      "faces": int(len(faces))}, indent=2) + "\n")
    return Path(out_dir)
