"""The visible hair surface S (supplement, "Visible surface extraction"), end to end.

1. marching cubes on f_hair and f_bust (:mod:`hairlib.surface.isosurface`);
2. visibility of every hair vertex from every training camera plus the extra top cameras,
   through the joined hair + bust mesh (:mod:`hairlib.surface.visibility`); hair vertices seen
   in more than ``min_views`` views are kept, and the hair faces with at least one kept vertex
   (``keep_faces`` 'any': the paper's "hair faces that are visible from at least one view") or
   with all three (``'all'``);
3. optionally (``remesh`` 'cluster') an automatic isotropic remesh to ``target_vertices``
   (:mod:`hairlib.surface.remesh`);
4. ``num_points`` area-uniform samples with normals for Stage II's Chamfer loss;
5. the scalp cut at ``scalp_distance`` (:mod:`hairlib.surface.scalp`).

Everything is in the scene's world frame, in the units of the grids (metres per the Stage I
contract, ``hairlib.coarse.grids``).
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from hairlib.coarse.grids import load_grid
from hairlib.io.scene_types import Camera
from hairlib.surface.config import SurfaceConfig
from hairlib.surface.isosurface import join_meshes, sdf_mesh, voxel_size
from hairlib.surface.remesh import drop_small_components, remesh_to_size, sample_points
from hairlib.surface.scalp import ScalpCut, cut_scalp, read_head_scalp
from hairlib.surface.visibility import top_cameras, view_counts

log = logging.getLogger("hairlib.surface")


@dataclass
class VisibleSurface:
    """Result of :func:`visible_surface`: the kept marching-cubes faces, the remeshed S, its samples."""

    kept: trimesh.Trimesh
    mesh: trimesh.Trimesh
    points: np.ndarray
    normals: np.ndarray
    stats: dict = field(default_factory=dict)


def head_axes(head_dir: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """World directions (3,) of the fitted head's up (+y of the model) and facing (+z), from
    ``head_dir/transform.json`` key ``model_to_world``. Raises ValueError naming the file."""
    p = Path(head_dir) / "transform.json"
    if not p.is_file():
        raise ValueError(f"{p}: not found (the head rule writes it)")
    try:
        M = np.asarray(json.loads(p.read_text())["model_to_world"], np.float64)
    except (KeyError, json.JSONDecodeError, TypeError) as e:
        raise ValueError(f"{p}: no readable 4x4 'model_to_world' ({e})") from e
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        raise ValueError(f"{p}: 'model_to_world' must be a finite 4x4, got shape {M.shape}")
    up, fwd = M[:3, :3] @ np.array([0.0, 1.0, 0.0]), M[:3, :3] @ np.array([0.0, 0.0, 1.0])
    return up / np.linalg.norm(up), fwd / np.linalg.norm(fwd)


def keep_visible(hair: trimesh.Trimesh, bust: trimesh.Trimesh, cameras: list[Camera], min_views: int,
                 eps: float, keep_faces: str = "all") -> tuple[trimesh.Trimesh, np.ndarray]:
    """The hair faces whose vertices are seen in more than ``min_views`` of ``cameras``: all three
    (``keep_faces`` 'all') or at least one (``'any'``: the face is seen somewhere).

    Returns:
        the kept sub-mesh (unreferenced vertices removed) and the (V_hair,) view counts.
    """
    if keep_faces not in ("all", "any"):
        raise ValueError(f"config key 'surface.keep_faces': 'all' or 'any', got {keep_faces!r}")
    joined, _ = join_meshes(hair, bust)
    counts = view_counts(np.asarray(hair.vertices), joined, cameras, eps)
    keep_v = counts > min_views
    faces = np.asarray(hair.faces)
    fk = keep_v[faces].all(1) if keep_faces == "all" else keep_v[faces].any(1)
    kept = trimesh.Trimesh(np.asarray(hair.vertices), faces[fk], process=False)
    kept.remove_unreferenced_vertices()
    return kept, counts


def visible_surface(hair: trimesh.Trimesh, bust: trimesh.Trimesh, cameras: list[Camera], cfg: SurfaceConfig,
                    eps: float) -> VisibleSurface:
    """Steps 2-4 of the module docstring on given meshes and cameras (training + top cameras).

    Raises:
        ValueError: no hair face is seen in more than ``cfg.min_views`` views.
    """
    t0 = time.perf_counter()
    kept, counts = keep_visible(hair, bust, cameras, cfg.min_views, eps, cfg.keep_faces)
    t1 = time.perf_counter()
    if len(kept.faces) == 0:
        raise ValueError(f"surface: no hair face is seen in more than {cfg.min_views} of {len(cameras)} views "
                         f"(config key 'surface.min_views'); is the hair SDF in the cameras' frame?")
    if cfg.remesh == "cluster":
        mesh, cell = remesh_to_size(kept, cfg.target_vertices, cfg.target_tolerance)
    else:
        mesh, cell = kept, float("nan")
    mesh = drop_small_components(mesh, cfg.min_component_faces)
    if len(mesh.faces) == 0:
        raise ValueError("surface: nothing is left after dropping pieces smaller than "
                         f"{cfg.min_component_faces} faces (config key 'surface.min_component_faces')")
    t2 = time.perf_counter()
    pts, nrm = sample_points(mesh, cfg.num_points, cfg.seed)
    stats = {
        "hair_mc_vertices": int(len(hair.vertices)), "hair_mc_faces": int(len(hair.faces)),
        "bust_mc_vertices": int(len(bust.vertices)),
        "views": len(cameras), "visible_vertex_fraction": float((counts > cfg.min_views).mean()),
        "kept_vertices": int(len(kept.vertices)), "kept_faces": int(len(kept.faces)),
        "kept_area_m2": float(kept.area),
        "surface_vertices": int(len(mesh.vertices)), "surface_faces": int(len(mesh.faces)),
        "surface_area_m2": float(mesh.area), "remesh_cell_m": cell,
        "points": int(len(pts)), "occlusion_eps_m": float(eps),
        "seconds_visibility": round(t1 - t0, 3), "seconds_remesh": round(t2 - t1, 3),
    }
    return VisibleSurface(kept, mesh, pts, nrm, stats)


def extract_surface(coarse_dir: str | Path, scene_dir: str | Path, head_dir: str | Path, out_dir: str | Path,
                    cfg: SurfaceConfig) -> dict:
    """Write ``out_dir``: visible_hair.ply, points.npz, scalp.obj (+ scalp_uv.npz), config.json,
    metrics.json (the module docstring's steps). Returns the metrics.

    Args:
        coarse_dir: Stage I folder with hair_sdf.npz and bust_sdf.npz.
        scene_dir: the scene (training cameras, bounding sphere).
        head_dir: the head fit (scalp_uv.npz, transform.json for the head's up and facing axes).
        out_dir: written in place (the caller makes it atomic).
    """
    from hairlib.geometry.rays import bounding_sphere
    from hairlib.io.meshes import write_mesh
    from hairlib.io.scene import load_scene
    from hairlib.stage_config import write_config

    cfg.validate()
    t0 = time.perf_counter()
    coarse_dir, out_dir = Path(coarse_dir), Path(out_dir)
    hair_grid = load_grid(coarse_dir / "hair_sdf.npz")
    bust_grid = load_grid(coarse_dir / "bust_sdf.npz")
    hair = sdf_mesh(hair_grid, cfg.level, "hair")
    bust = sdf_mesh(bust_grid, cfg.level, "bust")
    t_mc = time.perf_counter()
    scene = load_scene(scene_dir)
    centre, radius = bounding_sphere(scene.scale_mat)
    centre = centre.double().numpy()
    cams = list(scene.cameras)
    if cfg.top_cameras:
        up, fwd = head_axes(head_dir)
        cams += top_cameras(centre, radius, up, fwd, cfg.top_elevations_deg[:cfg.top_cameras], cfg.top_distance,
                            cfg.top_image_size)
    eps = cfg.occlusion_eps * voxel_size(hair_grid)
    vs = visible_surface(hair, bust, cams, cfg, eps)
    sv, sf, suv = read_head_scalp(head_dir)
    cut: ScalpCut = cut_scalp(sv, sf, suv, hair_grid, cfg.scalp_distance * radius)

    out_dir.mkdir(parents=True, exist_ok=True)
    vs.mesh.export(out_dir / "visible_hair.ply")
    np.savez_compressed(out_dir / "points.npz", points=vs.points.astype(np.float32),
                        normals=vs.normals.astype(np.float32))
    write_mesh(out_dir / "scalp.obj", cut.vertices, cut.faces, uv=cut.uv)
    np.savez_compressed(out_dir / "scalp_uv.npz", vertices=cut.vertices, faces=cut.faces, uv=cut.uv,
                        vertex_idx=cut.vertex_idx)
    write_config(cfg, out_dir / "config.json")
    metrics = {**vs.stats, "training_views": scene.num_views, "top_views": len(cams) - scene.num_views,
               "scalp_distance_scene_units": cut.distance, "sphere_radius": float(radius),
               "scalp_faces": int(len(cut.faces)), "scalp_faces_of_head": int(len(sf)),
               "seconds_marching_cubes": round(t_mc - t0, 3), "seconds": round(time.perf_counter() - t0, 3)}
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    log.info("visible surface: %d of %d hair vertices kept, remeshed to %d vertices (cell %.4g), %d points; "
             "scalp %d of %d faces; %.1f s", metrics["kept_vertices"], metrics["hair_mc_vertices"],
             metrics["surface_vertices"], metrics["remesh_cell_m"], metrics["points"], metrics["scalp_faces"],
             metrics["scalp_faces_of_head"], metrics["seconds"])
    return metrics
