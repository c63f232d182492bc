"""Stage I's figures against a synthetic subject's ground truth (issue #13, "Measured").

Everything is computed from the contract files alone (``coarse/hair_sdf.npz``, ``bust_sdf.npz``,
``surface/visible_hair.ply``, ``points.npz``), so every backend -- voxel grid, MLP, the GT
oracle -- is scored by the same code. World frame, metres (metric scenes only); thresholds in mm.

* ``hair_iou``, ``bust_iou``: masks of the grids' marching-cubes meshes, ray cast (embree) from the
  held-out views (``coarse/config.json`` key ``holdout``; all views when it has none), a pixel
  being hair / bust when the first surface its ray meets is; against the GT masks of
  ``scene/masks`` (>= 0.5); intersections and unions summed over the views.
* ``bust_chamfer_mm``: over the visible bust, i.e. surface samples of a bust seen (not self-occluded,
  inside the frame) by some view on a pixel whose GT bust mask is >= 0.5; the mean of the two
  one-way means (GT visible samples -> predicted bust, predicted visible samples -> GT bust).
* ``coverage``: share of GT strand points with f_hair < 0 or within 2 mm of the f_hair surface.
* ``tightness``: share of the hair volume (grid samples with f_hair < 0) farther than 1 cm from
  every GT strand (lower is tighter).
* ``orient_median_deg``: median undirected angle between beta and the GT strand tangent at GT
  strand points within 5 mm of S.
* ``gabor_median_deg``: median undirected error of the per-view Gabor maps (results/{subject}/
  orientation) against the projected GT directions on GT hair pixels, all views pooled
  (the per-view protocol of benchmarks/bench_orientation_synthetic.py).
  The details file adds ``orient_projected_median_deg``: beta projected into every view on the same
  pixels against the same GT (:func:`view_orientation_medians`), the like-for-like 2D figure.
* ``surface_recall``: share of the GT strand points visible in some view that lie within 5 mm of S;
  ``surface_precision``: share of S's samples (``points.npz``) within 5 mm of a GT strand point.

  "Visible" is FIRST-LAYER visibility (:func:`first_layer_zbuffers`): per view, a z-buffer holding at
  each pixel the smallest camera z of ALL the densified GT strand points that project to it (nearest
  pixel, ``np.minimum.at``), combined by ``min()`` with the GT depth map so that the bust (and any hair
  the points miss) still occludes; a point is visible in the view when it lies inside the frame and
  within ``EvalSettings.visible_tol`` of that z-buffer (or in front of it). Why not the GT depth map
  alone: the synthetic renderer's depth (``hairlib.synth.render``) is the per-pixel MEAN z of the first
  hits over the pixel footprint, and our subjects carry ~10k thick strands, far sparser than real hair,
  so some of a pixel's samples pass between the outer strands and hit deeper ones: the mean sits behind
  the outer layer, and with a few-mm tolerance points up to about a centimetre inside the hair volume
  counted as "visible" although no surface can show them (on the synth1 oracle, 2 mm tubes, the WHOLE
  marching-cubes hair mesh is within 5 mm of only 69 % of them, against 94 % of the first-layer ones:
  benchmarks/reports/surface_visibility.md). The depth-map figure is still reported, as
  ``surface_recall_depthmap`` in the details (tolerance ``depth_tol``).
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
import trimesh
from scipy.spatial import cKDTree

from hairlib.coarse.grids import SDFGrid, load_grid

log = logging.getLogger("hairlib.coarse")

#: the columns of results/tables/coarse.csv and the keys of the metrics dict, in this order
COLUMNS = ("subject", "hair_iou", "bust_iou", "bust_chamfer_mm", "coverage", "tightness", "orient_median_deg",
           "gabor_median_deg", "surface_recall", "surface_precision")


@dataclass(frozen=True)
class EvalSettings:
    """Thresholds (the issue's) and sample sizes of the evaluation."""

    coverage_mm: float = 2.0
    tightness_mm: float = 10.0
    near_surface_mm: float = 5.0
    visible_tol: float = 0.001
    """first-layer visibility (module docstring): a GT strand point is visible in a view when its camera z
    is within this of the view's z-buffer (min of the strand points' z and the GT depth map), metres;
    one ``point_spacing`` (the next point along the front strand). Larger tolerances let deeper points
    seen through the pixels no strand point falls in (where the deep mean-z depth map rules) count:
    on the synth1 oracle (2 mm tubes) the ceiling -- recall of the whole marching-cubes hair mesh --
    falls from 0.94 at 1 mm to 0.88 at 2 mm (benchmarks/reports/surface_visibility.md)."""
    depth_tol: float = 0.004
    """the old visibility of ``surface_recall_depthmap`` (details only): within this of the GT depth map, metres."""
    max_gt_points: int = 200_000
    """GT strand points used (a seeded subset of the densified strands)."""
    point_spacing: float = 0.001
    """GT strands are densified to this spacing, metres (nearest-point distances err by < spacing / 2)."""
    bust_samples: int = 100_000
    mask_threshold: float = 0.5
    seed: int = 0


# ---------------------------------------------------------------- ground truth helpers
def strand_points_tangents(strands, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``spacing`` metres along every strand (P, 3) and the unit tangent at each (P, 3)."""
    pts, tans = [], []
    for s in strands.split():
        s = np.asarray(s, np.float64)
        seg = np.diff(s, axis=0)
        ln = np.linalg.norm(seg, axis=1)
        ok = ln > 1e-12
        seg, ln, a = seg[ok], ln[ok], s[:-1][ok]
        if len(seg) == 0:
            continue
        k = np.maximum(np.ceil(ln / spacing).astype(np.int64), 1)
        idx = np.repeat(np.arange(len(seg)), k)
        t = (np.arange(int(k.sum())) - np.repeat(np.cumsum(k) - k, k)) / k[idx]
        pts.append(a[idx] + t[:, None] * seg[idx])
        tans.append(seg[idx] / ln[idx, None])
    if not pts:
        raise ValueError("coarse/evaluate.py: the ground-truth strands have no segment")
    return np.concatenate(pts), np.concatenate(tans)


def visible_in_depth(points: np.ndarray, cameras: Sequence, depths: Sequence[np.ndarray], tol: float) -> np.ndarray:
    """(N,) bool: seen in at least one view, i.e. inside the frame and within ``tol`` of that view's
    GT depth map (or in front of it) at the nearest pixel."""
    seen = np.zeros(len(points), bool)
    for cam, depth in zip(cameras, depths):
        uv, z = cam.project(points)
        c, r = np.rint(uv[:, 0]), np.rint(uv[:, 1])
        ok = (z > 0) & (c >= 0) & (r >= 0) & (c < depth.shape[1]) & (r < depth.shape[0])
        d = np.full(len(points), -np.inf)
        d[ok] = depth[r[ok].astype(int), c[ok].astype(int)]
        seen |= ok & (z <= d + tol)
    return seen


def first_layer_zbuffers(points: np.ndarray, cameras: Sequence, depths: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Per view, the first-layer z-buffer of the module docstring: (H, W) float64 camera z, metres.

    Args:
        points: (P, 3) world metres, ALL the densified GT strand points (a subset leaves holes
            through which deeper points would count as visible).
        cameras: one per view. depths: (H, W) GT depth maps (camera z, inf: background), one per view.
    Returns:
        ``min(depth, min z of the points projecting to the pixel)`` per view (inf where neither has one).
    """
    P = np.asarray(points, np.float64)
    out = []
    for cam, depth in zip(cameras, depths):
        uv, z = cam.project(P)
        c, r = np.rint(uv[:, 0]), np.rint(uv[:, 1])
        ok = (z > 0) & (c >= 0) & (r >= 0) & (c < depth.shape[1]) & (r < depth.shape[0])
        zb = np.full(depth.shape, np.inf)
        np.minimum.at(zb, (r[ok].astype(np.int64), c[ok].astype(np.int64)), z[ok])
        out.append(np.minimum(zb, np.asarray(depth, np.float64)))
    return out


def surface_recall_precision(S: trimesh.Trimesh, s_points: np.ndarray, gt_points: np.ndarray, visible: np.ndarray,
                             strand_tree: cKDTree, tol: float) -> tuple[float, float, np.ndarray]:
    """``surface_recall`` and ``surface_precision`` (module docstring) and the (N,) distances, metres, of the
    visible ``gt_points`` to S (NaN elsewhere).

    Args:
        S: the visible surface mesh. s_points: (M, 3) its samples (``points.npz``).
        gt_points: (N, 3) GT strand points; visible: (N,) bool, which of them are visible.
        strand_tree: KD-tree over all GT strand points. tol: the 5 mm threshold, metres.
    """
    from hairlib.surface.distance import MeshDistance

    d = np.full(len(gt_points), np.nan)
    if visible.any():
        d[visible] = MeshDistance(S)(gt_points[visible])
    recall = float((d[visible] <= tol).mean()) if visible.any() else float("nan")
    dp, _ = strand_tree.query(np.asarray(s_points, np.float64), distance_upper_bound=tol * 1.01)
    return recall, float((dp <= tol).mean()), d


# ---------------------------------------------------------------- the figures
def mask_ious(hair: trimesh.Trimesh, bust: trimesh.Trimesh, cameras: Sequence, gt_hair: Sequence[np.ndarray],
              gt_bust: Sequence[np.ndarray], threshold: float = 0.5) -> tuple[float, float]:
    """Hair and bust IoU of the meshes' first-hit masks against GT masks, pooled over the views."""
    from hairlib.surface.isosurface import join_meshes
    from hairlib.surface.visibility import render_first_hit

    joined, nh = join_meshes(hair, bust)
    acc = np.zeros((2, 2))
    for cam, mh, mb in zip(cameras, gt_hair, gt_bust):
        face, _ = render_first_hit(joined, cam)
        for row, (pred, gt) in enumerate((((face >= 0) & (face < nh), mh >= threshold),
                                          (face >= nh, mb >= threshold))):
            acc[row] += ((pred & gt).sum(), (pred | gt).sum())
    iou = np.where(acc[:, 1] > 0, acc[:, 0] / np.maximum(acc[:, 1], 1), np.nan)
    return float(iou[0]), float(iou[1])


def visible_bust_samples(mesh: trimesh.Trimesh, cameras: Sequence, gt_bust: Sequence[np.ndarray], n: int,
                         seed: int, eps: float = 5e-4, threshold: float = 0.5) -> np.ndarray:
    """Area-uniform samples of a bust mesh seen by some view on a GT-bust pixel (module docstring)."""
    from hairlib.surface.visibility import seen_by_camera

    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    keep = np.zeros(len(pts), bool)
    for cam, mb in zip(cameras, gt_bust):
        s = seen_by_camera(pts, mesh, cam, eps)
        uv, _ = cam.project(pts[s])
        c = np.clip(np.rint(uv[:, 0]).astype(int), 0, mb.shape[1] - 1)
        r = np.clip(np.rint(uv[:, 1]).astype(int), 0, mb.shape[0] - 1)
        idx = np.flatnonzero(s)
        keep[idx[mb[r, c] >= threshold]] = True
    return pts[keep]


def bust_chamfer_mm(pred: trimesh.Trimesh, gt: trimesh.Trimesh, cameras: Sequence, gt_bust: Sequence[np.ndarray],
                    n: int, seed: int) -> tuple[float, dict]:
    """Two-way Chamfer over the visible bust, mm (module docstring), and its one-way terms."""
    from hairlib.surface.distance import MeshDistance

    gv = visible_bust_samples(gt, cameras, gt_bust, n, seed)
    pv = visible_bust_samples(pred, cameras, gt_bust, n, seed + 1)
    if len(gv) == 0 or len(pv) == 0:
        return float("nan"), {"gt_visible_samples": len(gv), "pred_visible_samples": len(pv)}
    a = float(MeshDistance(pred)(gv).mean()) * 1e3
    b = float(MeshDistance(gt)(pv).mean()) * 1e3
    return 0.5 * (a + b), {"gt_to_pred_mm": a, "pred_to_gt_mm": b, "gt_visible_samples": int(len(gv)),
                           "pred_visible_samples": int(len(pv))}


def coverage(hair_grid: SDFGrid, hair_mesh: trimesh.Trimesh, points: np.ndarray, tol: float) -> float:
    """Share of ``points`` inside f_hair (f < 0) or within ``tol`` of its mesh surface."""
    from hairlib.surface.distance import MeshDistance

    with torch.no_grad():
        inside = hair_grid.query(torch.as_tensor(points, dtype=torch.float32)).numpy() < 0
    ok = inside.copy()
    if (~inside).any():
        ok[~inside] = MeshDistance(hair_mesh)(points[~inside]) <= tol
    return float(ok.mean())


def tightness(hair_grid: SDFGrid, strand_tree: cKDTree, tol: float) -> float:
    """Share of the grid samples inside f_hair farther than ``tol`` from every GT strand point."""
    X = hair_grid.coords().reshape(-1, 3)
    inside = (hair_grid.sdf.reshape(-1) < 0).numpy()
    if not inside.any():
        return float("nan")
    d, _ = strand_tree.query(X[inside].numpy().astype(np.float64), distance_upper_bound=tol * 1.01)
    return float((d > tol).mean())


def orientation_median_deg(hair_grid: SDFGrid, points: np.ndarray, tangents: np.ndarray) -> float:
    """Median undirected angle (deg) between beta at ``points`` and the GT ``tangents``; NaN without beta."""
    if hair_grid.orientation is None or len(points) == 0:
        return float("nan")
    with torch.no_grad():
        b = hair_grid.beta(torch.as_tensor(points, dtype=torch.float32)).numpy().astype(np.float64)
    cos = np.abs(np.einsum("nc,nc->n", b, tangents))
    return float(np.degrees(np.median(np.arccos(np.clip(cos, 0.0, 1.0)))))


def view_orientation_gt(scene, strands, threshold: float = 0.5):
    """Per view, the pixels and GT of the per-view orientation protocol (benchmarks/
    bench_orientation_synthetic.py): yields ``(i, gt, sel, depth)`` with ``gt`` (H, W) the projected GT
    strand angle (rad, ``ANGLE_CONVENTION``, NaN where no visible strand), ``sel`` (H, W) bool the GT
    hair pixels (mask >= ``threshold``) that have one, ``depth`` (H, W) the GT depth map (camera z, m)."""
    from hairlib.io.images import read_mask
    from hairlib.preprocess.orientation import strand_orientation_gt

    for i, name in enumerate(scene.names):
        depth = np.load(Path(scene.root) / "gt" / "depth" / f"{name}.npz")["depth"]
        gt, _, _ = strand_orientation_gt(strands.points, strands.counts, scene.cameras[i], depth)
        sel = (read_mask(scene.hair_mask_paths[i]) >= threshold) & np.isfinite(gt)
        yield i, gt, sel, depth


def _pooled_median_deg(errs: list[np.ndarray]) -> float:
    e = np.concatenate(errs) if errs else np.zeros(0)
    return float(np.degrees(np.median(e))) if len(e) else float("nan")


def gabor_median_deg(scene, strands, orientation_dir: str | Path, threshold: float = 0.5) -> float:
    """Median undirected error (deg) of the Gabor maps against the projected GT directions on GT
    hair pixels, all views pooled (the protocol of benchmarks/bench_orientation_synthetic.py)."""
    return view_orientation_medians(scene, strands, orientation_dir, None, threshold)[0]


def projected_beta_angles(hair_grid: SDFGrid, camera, rows: np.ndarray, cols: np.ndarray, depth: np.ndarray,
                          step: float = 1e-3) -> np.ndarray:
    """Image angle of beta projected into one view at the GT surface point behind each pixel.

    Args:
        hair_grid: f_hair with ``orientation`` (beta, world frame).
        camera: the view (``hairlib.io.scene_types.Camera``, OpenCV).
        rows, cols: (N,) int pixel indices (row = v, col = u; pixel centres at integers).
        depth: (H, W) GT depth map, camera z in metres; the pixel's point is its back-projection at that z.
        step: half-length of the world segment along beta that is projected, metres.
    Returns:
        (N,) angle in [0, pi), radians, ``ANGLE_CONVENTION`` (the Gabor maps' and L_dir's); NaN where
        beta projects to (almost) a point.
    """
    from hairlib.preprocess.orientation import direction_to_angle

    z = np.asarray(depth, np.float64)[rows, cols]
    pix = np.stack([cols, rows, np.ones_like(cols)], -1).astype(np.float64)
    x_cam = (pix @ np.linalg.inv(camera.K).T) * z[:, None]
    X = (x_cam - camera.t) @ camera.R  # R^T (x_cam - t), row vectors
    with torch.no_grad():
        b = hair_grid.beta(torch.as_tensor(X, dtype=torch.float32)).numpy().astype(np.float64)
    ua, _ = camera.project(X - step * b)
    ub, _ = camera.project(X + step * b)
    d = ub - ua
    ok = np.linalg.norm(d, axis=1) > 1e-6
    out = np.full(len(X), np.nan)
    if ok.any():
        out[ok] = direction_to_angle(d[ok])
    return out


def view_orientation_medians(scene, strands, orientation_dir: str | Path | None, hair_grid: SDFGrid | None,
                             threshold: float = 0.5) -> tuple[float, float]:
    """Per-view 2D orientation errors on the same GT hair pixels against the same projected GT, deg,
    all views pooled: ``(gabor, beta_projected)``.

    ``gabor``: the Gabor maps of ``orientation_dir`` (NaN when None). ``beta_projected``: Stage I's beta
    projected into each view at the GT surface point behind the pixel (:func:`projected_beta_angles`;
    NaN without beta), the like-for-like test of "fusion over views helps": the 3D
    ``orient_median_deg`` of random directions is 60 deg, the 2D error of random angles 45.
    """
    from hairlib.preprocess.orientation import load_orientation, undirected_angle_error

    if orientation_dir is None and (hair_grid is None or hair_grid.orientation is None):
        return float("nan"), float("nan")
    g_errs, b_errs = [], []
    for i, gt, sel, depth in view_orientation_gt(scene, strands, threshold):
        if orientation_dir is not None:
            f = Path(orientation_dir) / f"{scene.names[i]}.npz"
            if not f.is_file():
                raise ValueError(f"{f}: missing orientation map (rule orientation)")
            g_errs.append(undirected_angle_error(load_orientation(f).angle[sel], gt[sel]))
        if hair_grid is not None and hair_grid.orientation is not None:
            s = sel & np.isfinite(depth)
            r, c = np.nonzero(s)
            a = projected_beta_angles(hair_grid, scene.cameras[i], r, c, depth)
            ok = np.isfinite(a)
            b_errs.append(undirected_angle_error(a[ok], gt[r[ok], c[ok]]))
    gabor = _pooled_median_deg(g_errs) if orientation_dir is not None else float("nan")
    beta = _pooled_median_deg(b_errs) if b_errs else float("nan")
    return gabor, beta


# ---------------------------------------------------------------- one subject
def _holdout(coarse_dir: Path, n_views: int) -> tuple[list[int], str]:
    """Held-out view indices from ``coarse/config.json`` key ``holdout`` (all views when absent or empty)."""
    p = coarse_dir / "config.json"
    hold: list[int] = []
    if p.is_file():
        try:
            hold = [int(i) for i in json.loads(p.read_text()).get("holdout", []) or []]
        except (json.JSONDecodeError, TypeError, ValueError) as e:
            raise ValueError(f"{p}: key 'holdout' must be a list of view indices ({e})") from e
    bad = [i for i in hold if not 0 <= i < n_views]
    if bad:
        raise ValueError(f"{p}: held-out view(s) {bad} outside the scene's {n_views} views")
    if hold:
        return hold, "holdout"
    return list(range(n_views)), "all views (coarse/config.json names no held-out view)"


def evaluate_coarse_details(coarse_dir: str | Path, surface_dir: str | Path, scene_dir: str | Path,
                            orientation_dir: str | Path | None, *, subject: str,
                            settings: EvalSettings | None = None) -> tuple[dict, dict]:
    """:func:`evaluate_coarse` plus a dict of details (one-way Chamfer terms, counts, views, seconds)."""
    from hairlib.io.images import read_mask
    from hairlib.io.meshes import read_mesh
    from hairlib.io.scene import load_scene
    from hairlib.io.strands import read_strands
    from hairlib.surface.distance import MeshDistance
    from hairlib.surface.isosurface import sdf_mesh

    st = settings or EvalSettings()
    coarse_dir, surface_dir = Path(coarse_dir), Path(surface_dir)
    t0 = time.perf_counter()
    scene = load_scene(scene_dir)
    if (scene.meta or {}).get("scene_units", "m") != "m":
        raise ValueError(f"{scene_dir}/scene.json: Stage I evaluation needs a metric scene (thresholds in mm), "
                         f"got scene_units {scene.meta.get('scene_units')!r}")
    if scene.gt_strands is None or scene.gt_bust is None or scene.hair_mask_paths is None \
            or scene.bust_mask_paths is None:
        raise ValueError(f"{scene_dir}: Stage I evaluation needs gt/strands.*, gt/bust.obj and masks/{{hair,bust}} "
                         f"(a synthetic subject)")
    hair_grid = load_grid(coarse_dir / "hair_sdf.npz")
    bust_grid = load_grid(coarse_dir / "bust_sdf.npz")
    hair_mesh, bust_mesh = sdf_mesh(hair_grid, 0.0, "hair"), sdf_mesh(bust_grid, 0.0, "bust")
    S = trimesh.load(surface_dir / "visible_hair.ply", process=False)
    with np.load(surface_dir / "points.npz") as z:
        s_points = np.asarray(z["points"], np.float64)
    gt_bust = read_mesh(scene.gt_bust)
    strands = read_strands(scene.gt_strands)
    hair_m = [read_mask(p) for p in scene.hair_mask_paths]
    bust_m = [read_mask(p) for p in scene.bust_mask_paths]
    depths = [np.load(Path(scene.root) / "gt" / "depth" / f"{n}.npz")["depth"] for n in scene.names]

    hold, hold_note = _holdout(coarse_dir, scene.num_views)
    hiou, biou = mask_ious(hair_mesh, bust_mesh, [scene.cameras[i] for i in hold], [hair_m[i] for i in hold],
                           [bust_m[i] for i in hold], st.mask_threshold)
    t_iou = time.perf_counter()
    chamfer, ch = bust_chamfer_mm(bust_mesh, gt_bust, scene.cameras, bust_m, st.bust_samples, st.seed)
    t_bust = time.perf_counter()

    P, T = strand_points_tangents(strands, st.point_spacing)
    tree = cKDTree(P)
    rng = np.random.default_rng(st.seed)
    sub = rng.choice(len(P), min(st.max_gt_points, len(P)), replace=False)
    Ps, Ts = P[sub], T[sub]
    cov = coverage(hair_grid, hair_mesh, Ps, st.coverage_mm * 1e-3)
    tight = tightness(hair_grid, tree, st.tightness_mm * 1e-3)
    t_vol = time.perf_counter()

    d_S = MeshDistance(S)(Ps)
    near = d_S <= st.near_surface_mm * 1e-3
    orient = orientation_median_deg(hair_grid, Ps[near], Ts[near])
    vis = visible_in_depth(Ps, scene.cameras, first_layer_zbuffers(P, scene.cameras, depths), st.visible_tol)
    recall = float(near[vis].mean()) if vis.any() else float("nan")
    vis_depth = visible_in_depth(Ps, scene.cameras, depths, st.depth_tol)
    recall_depthmap = float(near[vis_depth].mean()) if vis_depth.any() else float("nan")
    dp, _ = tree.query(s_points, distance_upper_bound=st.near_surface_mm * 1e-3 * 1.01)
    precision = float((dp <= st.near_surface_mm * 1e-3).mean())
    t_surf = time.perf_counter()
    gabor, beta_2d = view_orientation_medians(scene, strands, orientation_dir, hair_grid, st.mask_threshold)
    t_gab = time.perf_counter()

    metrics = dict(zip(COLUMNS, (subject, hiou, biou, chamfer, cov, tight, orient, gabor, recall, precision)))
    details = {**ch, "iou_views": [scene.names[i] for i in hold], "iou_views_source": hold_note,
               "gt_points": int(len(Ps)), "gt_points_visible": int(vis.sum()), "gt_points_near_S": int(near.sum()),
               "surface_recall_depthmap": recall_depthmap, "gt_points_visible_depthmap": int(vis_depth.sum()),
               "surface_samples": int(len(s_points)), "orientation_field": hair_grid.orientation is not None,
               "orient_projected_median_deg": beta_2d,
               "gabor_maps": str(orientation_dir) if orientation_dir else None,
               "settings": {k: getattr(st, k) for k in st.__dataclass_fields__},
               "seconds": {"iou": round(t_iou - t0, 2), "bust": round(t_bust - t_iou, 2),
                           "coverage_tightness": round(t_vol - t_bust, 2), "surface": round(t_surf - t_vol, 2),
                           "gabor": round(t_gab - t_surf, 2), "total": round(t_gab - t0, 2)}}
    log.info("coarse metrics of %s: %s", subject, {k: (round(v, 4) if isinstance(v, float) else v)
                                                   for k, v in metrics.items()})
    return metrics, details


def evaluate_coarse(coarse_dir: str | Path, surface_dir: str | Path, scene_dir: str | Path,
                    orientation_dir: str | Path | None, *, subject: str, settings: EvalSettings | None = None) -> dict:
    """Every Stage I figure of issue #13 for one synthetic subject (module docstring).

    Args:
        coarse_dir: Stage I outputs (hair_sdf.npz with ``orientation``, bust_sdf.npz, config.json).
        surface_dir: the visible surface (visible_hair.ply, points.npz).
        scene_dir: the scene with ground truth (gt/strands.*, gt/bust.obj, gt/depth/, masks/).
        orientation_dir: the Gabor maps (NNN.npz); None gives NaN for ``gabor_median_deg``.
        subject: the subject id (first column).
    Returns:
        a dict with exactly the keys :data:`COLUMNS` (shares as fractions 0-1, angles in degrees,
        Chamfer in mm; NaN where a figure cannot be computed, e.g. no orientation field).
    Raises:
        ValueError: a scene without ground truth or not metric, a missing file.
    """
    return evaluate_coarse_details(coarse_dir, surface_dir, scene_dir, orientation_dir, subject=subject,
                                   settings=settings)[0]


def _json_value(v):
    return None if isinstance(v, float) and not math.isfinite(v) else v


def write_metrics(metrics: dict, out_json: str | Path, details: dict | None = None) -> Path:
    """Write ``metrics`` (NaN as null) to ``out_json`` atomically, and ``details`` beside it as
    ``<stem>_details.json`` when given."""
    out = Path(out_json)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".tmp" + out.suffix)
    tmp.write_text(json.dumps({k: _json_value(v) for k, v in metrics.items()}, indent=2) + "\n")
    tmp.replace(out)
    if details is not None:
        d = out.with_name(out.stem + "_details.json")
        d.write_text(json.dumps(details, indent=2, default=str) + "\n")
    return out


def write_coarse_table(metrics_files: Sequence[str | Path], out_csv: str | Path, out_md: str | Path,
                       out_tex: str | Path) -> None:
    """results/tables/coarse.{csv,md,tex}: one row per subject, columns :data:`COLUMNS` in order."""
    import pandas as pd

    rows = []
    for f in metrics_files:
        data = json.loads(Path(f).read_text())
        missing = [c for c in COLUMNS if c not in data]
        if missing:
            raise ValueError(f"{f}: missing key(s) {missing}")
        rows.append({c: data[c] for c in COLUMNS})
    df = pd.DataFrame(rows, columns=list(COLUMNS)).sort_values("subject", kind="stable")
    for p in (out_csv, out_md, out_tex):
        Path(p).parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(out_csv, index=False, float_format="%.6g")

    def fmt(v):
        return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else (
            f"{v:.3f}" if isinstance(v, float) else str(v))

    head = "| " + " | ".join(COLUMNS) + " |\n|" + "---|" * len(COLUMNS) + "\n"
    body = "".join("| " + " | ".join(fmt(r[c]) for c in COLUMNS) + " |\n" for r in df.to_dict("records"))
    Path(out_md).write_text(head + body)
    tex_cols = [c.replace("_", r"\_") for c in COLUMNS]
    lines = [r"\begin{tabular}{l" + "r" * (len(COLUMNS) - 1) + "}", r"\toprule", " & ".join(tex_cols) + r" \\",
             r"\midrule"]
    lines += [" & ".join(fmt(r[c]).replace("_", r"\_").replace("–", "--") for c in COLUMNS) + r" \\"
              for r in df.to_dict("records")]
    lines += [r"\bottomrule", r"\end{tabular}"]
    Path(out_tex).write_text("\n".join(lines) + "\n")
