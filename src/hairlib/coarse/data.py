"""Stage I's inputs, read once and moved to the unit frame.

* the scene (cameras, images) in metres: ``hairlib.geometry.metric.load_metric_scene`` when it
  exists, else ``load_scene`` scaled by the head fit's ``scene_to_metres`` (transform.json);
* masks from ``masks/{hair,bust,person}/NNN.png`` and Gabor maps from ``orientation/NNN.npz``;
  a view whose mask or map is missing or empty is dropped with a warning naming it;
* the head mesh ``head/head.obj`` (scene units, scaled to metres), as surface samples with
  normals and an inside/outside grid.

Unit frame: X_unit = (X_metres - centre) / radius, with the bounding sphere of ``scale_mat``
(its radius times ``CoarseConfig.bound_scale``).
A camera x_cam = R X + t becomes x_cam / radius = R X_unit + (R centre + t) / radius.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hairlib.geometry.cameras import CameraBatch
from hairlib.io.scene_types import Camera, Scene

from .config import CoarseConfig

log = logging.getLogger("hairlib.coarse")


@dataclass
class CoarseData:
    """Everything training reads, on one device, unit frame.

    Attributes:
        names: view names of the kept views; ``train`` / ``val``: indices into them.
        cams: (V) cameras, unit frame. rgb: (V, H, W, 3) in [0, 1]. hair, bust, person: (V, H, W).
        angle: (V, H, W) Gabor angle (rad, ANGLE_CONVENTION); conf: (V, H, W) confidence 1 / Var^2.
        head_pts, head_normals: (K, 3) head-mesh surface samples and unit outward normals.
        head_inside: (M, M, M) bool grid over [-1, 1]^3: inside the head mesh.
        hull: (M', M', M') bool visual hull of the training views' person masks (or all True).
        head_sdf: (N, N, N) signed distance to the head mesh over [-1, 1]^3 (unit frame, i along x,
            negative inside) at the first grid resolution, f_bust's initial value (``bust_init:
            head``, grid backend); None otherwise.
        centre: (3,) metres, radius: metres (unit frame -> world).
        dropped: view name -> reason.
        head_mesh: the fitted head mesh (trimesh.Trimesh, world frame, metres), or None.
    """

    names: list[str]
    train: list[int]
    val: list[int]
    cams: CameraBatch
    rgb: torch.Tensor
    hair: torch.Tensor
    bust: torch.Tensor
    person: torch.Tensor
    angle: torch.Tensor
    conf: torch.Tensor
    head_pts: torch.Tensor
    head_normals: torch.Tensor
    head_inside: torch.Tensor
    hull: torch.Tensor
    centre: np.ndarray
    radius: float
    dropped: dict[str, str] = field(default_factory=dict)
    head_sdf: torch.Tensor | None = None
    head_mesh: Any = None

    def to_world(self, x: np.ndarray) -> np.ndarray:
        """(..., 3) unit-frame points -> world metres."""
        return np.asarray(x) * self.radius + self.centre


def _metric_scene(scene_dir: Path, head_dir: Path) -> tuple[Scene, float]:
    """The scene in metres and the factor applied to its head mesh (scene units -> metres)."""
    from hairlib.head import scene_to_metres

    try:
        from hairlib.geometry.metric import load_metric_scene  # issue 12a; may not exist yet
    except ImportError:
        load_metric_scene = None
    f = scene_to_metres(head_dir)
    if load_metric_scene is not None:
        return load_metric_scene(scene_dir, head_dir), f
    from hairlib.io.scene import load_scene

    scene = load_scene(scene_dir)
    if f != 1.0:
        log.info("coarse: scene units -> metres by scene_to_metres = %.6g (%s)", f, Path(head_dir) / "transform.json")
        scene.cameras = [Camera(c.K, c.R, np.asarray(c.t) * f, c.width, c.height) for c in scene.cameras]
        S = np.array(scene.scale_mat, dtype=np.float64)
        S[:3, :] *= f
        scene.scale_mat = S
    return scene, f


def _view_inputs(name: str, masks_dir: Path, orient_dir: Path) -> tuple[dict[str, np.ndarray] | None, str]:
    from hairlib.io.images import read_mask
    from hairlib.preprocess.orientation import load_orientation

    out: dict[str, np.ndarray] = {}
    for kind in ("hair", "bust", "person"):
        p = masks_dir / kind / f"{name}.png"
        if not p.is_file():
            return None, f"{p} missing"
        out[kind] = read_mask(p)
    if out["person"].max() < 0.5:
        return None, f"{masks_dir / 'person' / (name + '.png')} is empty"
    if out["hair"].max() < 0.5:
        return None, f"{masks_dir / 'hair' / (name + '.png')} is empty"
    p = orient_dir / f"{name}.npz"
    if not p.is_file():
        return None, f"{p} missing"
    om = load_orientation(p)
    if not np.any(om.confidence[out["hair"] > 0.5] > 0):
        return None, f"{p} has zero confidence over the hair mask"
    out["angle"], out["conf"] = om.angle, om.confidence
    return out, ""


def _head_samples(mesh, centre: np.ndarray, radius: float, n: int, res: int, seed: int):
    """Surface samples with unit outward normals, and an inside grid (res^3 over [-1, 1]^3): ray-parity
    containment (trimesh, embree) for a watertight mesh, else the sign of (x - q) . n_q at the
    nearest surface sample q."""
    import trimesh

    m = trimesh.Trimesh((np.asarray(mesh.vertices) - centre) / radius, np.asarray(mesh.faces), process=False)
    pts, fi = trimesh.sample.sample_surface(m, max(n, 20000), seed=seed)
    nrm = m.face_normals[fi]
    a = np.linspace(-1, 1, res)
    X = np.stack(np.meshgrid(a, a, a, indexing="ij"), -1).reshape(-1, 3)
    if m.is_watertight:
        inside = m.contains(X)
    else:
        from scipy.spatial import cKDTree

        log.warning("coarse: head mesh is not watertight: inside test by the nearest surface normal")
        _, j = cKDTree(pts).query(X, workers=1)
        inside = ((X - pts[j]) * nrm[j]).sum(-1) < 0
    return pts.astype(np.float32), nrm.astype(np.float32), np.asarray(inside).reshape(res, res, res)


def mesh_signed_distance(mesh, points: np.ndarray, spacing: float) -> np.ndarray:
    """(N,) float32 signed distance (the mesh's units, negative inside) of (N, 3) ``points`` to ``mesh``:
    the distance to the surface (:class:`hairlib.surface.distance.MeshDistance`, surface samples
    ``spacing`` apart), signed by ray-parity containment (watertight) or by the nearest face normal."""
    from hairlib.surface.distance import MeshDistance

    X = np.asarray(points, np.float64).reshape(-1, 3)
    d = MeshDistance(mesh, spacing=spacing, k=8)(X)
    if mesh.is_watertight:
        inside = mesh.contains(X)
    else:
        from scipy.spatial import cKDTree

        _, j = cKDTree(mesh.triangles_center).query(X, workers=1)
        inside = ((X - mesh.triangles_center[j]) * mesh.face_normals[j]).sum(-1) < 0
    return np.where(inside, -d, d).astype(np.float32)


def head_sdf_grid(mesh, centre: np.ndarray, radius: float, res: int) -> np.ndarray:
    """(res, res, res) float32 signed distance (unit frame, negative inside) to ``mesh`` (metres) at the
    points of [-1, 1]^3 (i along x), by :func:`mesh_signed_distance`."""
    import trimesh

    m = trimesh.Trimesh((np.asarray(mesh.vertices) - centre) / radius, np.asarray(mesh.faces), process=False)
    a = np.linspace(-1, 1, res)
    X = np.stack(np.meshgrid(a, a, a, indexing="ij"), -1).reshape(-1, 3)
    return mesh_signed_distance(m, X, 1.0 / res).reshape(res, res, res)


def load_coarse_data(scene_dir: str | Path, masks_dir: str | Path, orientation_dir: str | Path,
                     head_dir: str | Path, cfg: CoarseConfig, device: torch.device) -> CoarseData:
    """Read Stage I's inputs (module docstring). Raises ValueError naming the file or config key."""
    from hairlib.geometry.rays import bounding_sphere
    from hairlib.io.images import read_image
    from hairlib.io.meshes import read_mesh

    from .sampler import visual_hull

    scene_dir, masks_dir, orientation_dir, head_dir = map(Path, (scene_dir, masks_dir, orientation_dir, head_dir))
    scene, f = _metric_scene(scene_dir, head_dir)
    kept, per_view, dropped = [], [], {}
    for i, name in enumerate(scene.names):
        v, why = _view_inputs(name, masks_dir, orientation_dir)
        if v is None:
            log.warning("coarse: dropping view %s: %s", name, why)
            dropped[name] = why
            continue
        v["rgb"] = read_image(scene.image_paths[i]).astype(np.float32) / 255.0
        kept.append(i)
        per_view.append(v)
    sizes = {p["rgb"].shape[:2] for p in per_view}
    if len(sizes) > 1:
        raise ValueError(f"{scene_dir}: Stage I needs one image size for every view, got {sorted(sizes)}")
    val = [k for k, i in enumerate(kept) if i in set(cfg.holdout)]
    train = [k for k in range(len(kept)) if k not in val]
    if len(train) < cfg.min_views:
        raise ValueError(f"{scene_dir}: only {len(train)} usable training view(s) (config key 'coarse.min_views' = "
                         f"{cfg.min_views}; dropped: {dropped or 'none'}; held out: {[scene.names[kept[k]] for k in val]})")
    centre_t, radius = bounding_sphere(scene.scale_mat)
    radius = float(radius) * cfg.bound_scale
    centre = centre_t.double().numpy()
    cams = CameraBatch.from_cameras([scene.cameras[i] for i in kept], device=device)
    cams.t = (torch.einsum("bij,j->bi", cams.R, torch.as_tensor(centre, dtype=cams.R.dtype, device=device))
              + cams.t) / radius
    stack = lambda k: torch.as_tensor(np.stack([p[k] for p in per_view]), device=device)  # noqa: E731
    mesh = read_mesh(head_dir / "head.obj")
    mesh.vertices = np.asarray(mesh.vertices) * f
    hp, hn, inside = _head_samples(mesh, centre, radius, cfg.head_samples * 8, cfg.carve_resolution, cfg.seed)
    head_sdf = None
    if cfg.backend == "grid" and cfg.bust_init == "head":
        head_sdf = torch.as_tensor(head_sdf_grid(mesh, centre, radius, int(cfg.grid_res[0])), device=device)
    person = stack("person")
    res = cfg.carve_resolution
    hull = (visual_hull(cams[train], person[train], res, cfg.carve_dilate_px) if cfg.carve
            else torch.ones(res, res, res, dtype=torch.bool, device=device))
    log.info("coarse: %d views kept (%d train, %d held out: %s), %d dropped; bounding sphere radius %.4f m; "
             "visual hull %.1f%% of the cube", len(kept), len(train), len(val), [scene.names[kept[k]] for k in val],
             len(dropped), radius, 100 * float(hull.float().mean()))
    return CoarseData(
        names=[scene.names[i] for i in kept], train=train, val=val, cams=cams, rgb=stack("rgb"),
        hair=stack("hair"), bust=stack("bust"), person=person, angle=stack("angle"), conf=stack("conf"),
        head_pts=torch.as_tensor(hp, device=device), head_normals=torch.as_tensor(hn, device=device),
        head_inside=torch.as_tensor(inside, device=device), hull=hull, centre=centre, radius=float(radius),
        dropped=dropped, head_sdf=head_sdf, head_mesh=mesh)
