"""Stage I metrics (hairlib.coarse.evaluate) on analytic fixtures with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import trimesh
from scipy.spatial import cKDTree

from hairlib.coarse.evaluate import (
    COLUMNS, bust_chamfer_mm, coverage, first_layer_zbuffers, mask_ious, orientation_median_deg,
    projected_beta_angles, strand_points_tangents, surface_recall_precision, tightness, visible_in_depth, write_coarse_table,
)
from hairlib.coarse.grids import SDFGrid
from hairlib.geometry.rigs import intrinsics, look_at
from hairlib.io.scene_types import Camera
from hairlib.surface.distance import MeshDistance
from hairlib.surface.isosurface import sdf_mesh


def sphere_grid(radius=0.1, n=64, half=0.14, center=(0.0, 0.0, 0.0), orientation=None) -> SDFGrid:
    c = np.asarray(center, float)
    ax = [np.linspace(c[a] - half, c[a] + half, n) for a in range(3)]
    X = np.stack(np.meshgrid(*ax, indexing="ij"), -1)
    sdf = torch.as_tensor((np.linalg.norm(X - c, axis=-1) - radius).astype(np.float32))
    o = None if orientation is None else torch.as_tensor(np.broadcast_to(orientation, sdf.shape + (3,)).copy(),
                                                          dtype=torch.float32)
    return SDFGrid(sdf, torch.as_tensor(c - half, dtype=torch.float32), torch.as_tensor(c + half, dtype=torch.float32), o)


def on_sphere(n, radius, seed=0):
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return radius * v / np.linalg.norm(v, axis=1, keepdims=True)


def test_coverage_of_points_on_and_off_the_sphere():
    g = sphere_grid()
    mesh = sdf_mesh(g)
    assert coverage(g, mesh, on_sphere(3000, 0.1), 0.002) == 1.0
    assert coverage(g, mesh, on_sphere(3000, 0.05), 0.002) == 1.0  # inside
    assert coverage(g, mesh, on_sphere(3000, 0.1015), 0.002) == 1.0  # 1.5 mm out
    assert coverage(g, mesh, on_sphere(3000, 0.104), 0.002) == 0.0  # 4 mm out
    half = np.concatenate([on_sphere(1000, 0.1), on_sphere(1000, 0.11, seed=1)])
    assert coverage(g, mesh, half, 0.002) == 0.5


def test_mesh_distance_is_exact_on_flat_faces():
    box = trimesh.creation.box(extents=(0.2, 0.2, 0.2))
    rng = np.random.default_rng(0)
    p = np.column_stack([rng.uniform(-0.08, 0.08, 500), rng.uniform(-0.08, 0.08, 500), np.full(500, 0.1 + 0.0123)])
    d = MeshDistance(box, spacing=0.01)(p)
    assert np.allclose(d, 0.0123, atol=1e-9)


def camera(pos, size=128, fov=20.0) -> Camera:
    R, t = look_at(np.asarray(pos, float), np.zeros(3), np.array([0.0, 1.0, 0.0]))
    return Camera(intrinsics(size, size, fov), R, t, size, size)


def disc_mask(cam: Camera, centre, radius) -> np.ndarray:
    """Silhouette of a sphere seen from far away: a disc of angular radius asin(r / D)."""
    uv, z = cam.project(np.asarray(centre, float)[None])
    D = np.linalg.norm(cam.center - centre)
    R = cam.K[0, 0] * math.tan(math.asin(radius / D))
    vv, uu = np.mgrid[0:cam.height, 0:cam.width]
    return (((uu - uv[0, 0]) ** 2 + (vv - uv[0, 1]) ** 2) <= R**2).astype(np.float32), R


def disc_iou(R, d):
    a = 2 * R**2 * math.acos(d / (2 * R)) - 0.5 * d * math.sqrt(4 * R**2 - d**2)
    return a / (2 * math.pi * R**2 - a)


def test_mask_iou_for_a_known_offset():
    hair = trimesh.creation.icosphere(subdivisions=5, radius=0.1)
    bust = trimesh.creation.icosphere(subdivisions=5, radius=0.1)
    bust.apply_translation((0.0, -0.3, 0.0))
    cam = camera((0.0, -0.15, 2.0), size=160, fov=20.0)
    shift = 0.04  # the GT hair sphere sits 4 cm to the side
    gt_hair, R = disc_mask(cam, (shift, 0.0, 0.0), 0.1)
    gt_bust, _ = disc_mask(cam, (0.0, -0.3, 0.0), 0.1)
    hiou, biou = mask_ious(hair, bust, [cam], [gt_hair], [gt_bust])
    d_px = cam.project(np.array([[shift, 0.0, 0.0]]))[0][0, 0] - cam.project(np.zeros((1, 3)))[0][0, 0]
    assert hiou == pytest.approx(disc_iou(R, abs(d_px)), abs=0.02)
    assert 0.4 < hiou < 0.8
    assert biou > 0.97
    same, _ = mask_ious(hair, bust, [cam], [disc_mask(cam, (0, 0, 0), 0.1)[0]], [gt_bust])
    assert same > 0.97


def test_tightness_of_a_ball_filled_half_way():
    g = sphere_grid(radius=0.1, n=64)
    ax = np.arange(-0.05, 0.0501, 0.002)
    X = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3)
    inner = X[np.linalg.norm(X, axis=1) <= 0.05]  # "strands" fill the inner ball of radius 5 cm
    t = tightness(g, cKDTree(inner), 0.01)
    assert t == pytest.approx(1 - 0.06**3 / 0.1**3, abs=0.03)  # farther than 1 cm: the shell 6..10 cm
    full = X[np.linalg.norm(X, axis=1) <= 0.05] * 2.0  # spacing 4 mm over the whole ball: all within 1 cm
    assert tightness(g, cKDTree(full), 0.01) < 0.01


def test_orientation_error_is_undirected():
    g = sphere_grid(orientation=np.array([1.0, 0.0, 0.0], np.float32))
    p = on_sphere(200, 0.05)
    a = np.radians(30.0)
    tan = np.tile([math.cos(a), math.sin(a), 0.0], (200, 1))
    tan[::2] *= -1  # flipped tangents are the same orientation
    assert orientation_median_deg(g, p, tan) == pytest.approx(30.0, abs=0.1)
    assert math.isnan(orientation_median_deg(sphere_grid(), p, tan))  # no beta: NaN, not a number made up


def test_projected_beta_angle_in_the_shared_image_convention():
    """beta along world x seen from +z (camera up +y): a horizontal image line, pi/2 in the convention
    (0 = image vertical); along world y: vertical, 0; along the viewing axis: radial."""
    cam = camera((0.0, 0.0, 0.7), size=64)
    rows, cols = np.array([20, 32, 40]), np.array([30, 32, 25])
    depth = np.full((64, 64), 0.7)
    for beta, want in (((1.0, 0.0, 0.0), math.pi / 2), ((0.0, 1.0, 0.0), 0.0)):
        a = projected_beta_angles(sphere_grid(orientation=np.array(beta, np.float32)), cam, rows, cols, depth)
        err = np.minimum(np.mod(np.abs(a - want), math.pi), math.pi - np.mod(np.abs(a - want), math.pi))
        assert np.degrees(err).max() < 1.0, (beta, a)
    diag = projected_beta_angles(sphere_grid(orientation=np.array([1.0, -1.0, 0.0], np.float32) / math.sqrt(2)),
                                 cam, rows[1:2], cols[1:2], depth)
    assert diag[0] == pytest.approx(math.pi / 4, abs=0.02)  # world x right, -y = image down: top-left to bottom-right
    # along the viewing axis the projection is the radial line through the principal point (perspective)
    along = projected_beta_angles(sphere_grid(orientation=np.array([0.0, 0.0, 1.0], np.float32)), cam,
                                  rows[2:], cols[2:], depth)
    radial = math.atan2(cols[2] - cam.K[0, 2], rows[2] - cam.K[1, 2]) % math.pi  # (dx, dy) = (sin a, cos a)
    assert along[0] == pytest.approx(radial, abs=0.02)


def test_bust_chamfer_of_two_concentric_spheres():
    pred = trimesh.creation.icosphere(subdivisions=5, radius=0.1)
    gt = trimesh.creation.icosphere(subdivisions=5, radius=0.103)
    cams = [camera((0.8 * math.sin(a), 0.0, 0.8 * math.cos(a)), size=96) for a in np.linspace(0, 2 * np.pi, 6, False)]
    full = [np.ones((96, 96), np.float32)] * len(cams)
    c, info = bust_chamfer_mm(pred, gt, cams, full, 20_000, 0)
    assert c == pytest.approx(3.0, abs=0.15)
    assert info["gt_visible_samples"] > 0.5 * 20_000
    # a GT bust mask showing only the left half of every image: fewer samples count, same distance
    left = np.zeros((96, 96), np.float32)
    left[:, :48] = 1
    c2, info2 = bust_chamfer_mm(pred, gt, cams, [left] * len(cams), 20_000, 0)
    assert c2 == pytest.approx(3.0, abs=0.15) and info2["gt_visible_samples"] < info["gt_visible_samples"]


def test_strand_points_and_depth_visibility():
    from hairlib.io.strandset import StrandSet

    s = StrandSet.from_list([np.array([[0.0, 0, 0], [0.01, 0, 0], [0.01, 0.02, 0]])])
    P, T = strand_points_tangents(s, 0.001)
    assert len(P) == 30 and np.allclose(T[:10], [1, 0, 0]) and np.allclose(T[10:], [0, 1, 0])
    cam = camera((0.0, 0.0, 1.0), size=32)
    depth = np.full((32, 32), 0.9)  # a wall 0.9 m in front of the camera hides the strand at 1.0 m
    assert not visible_in_depth(P, [cam], [depth], 0.004).any()
    assert visible_in_depth(P, [cam], [np.full((32, 32), 1.0)], 0.004).all()


def two_sheets(cam, z_front=0.95, z_back=0.97, n=40):
    """Two parallel sheets of points facing ``cam`` (at +z 1 m looking at the origin), 1 mm apart in x / y,
    covering the central part of its image: world z = 1 - z_front and 1 - z_back."""
    g = np.linspace(-0.02, 0.02, n)
    X, Y = np.meshgrid(g, g)
    sheet = lambda zc: np.stack([X.ravel(), Y.ravel(), np.full(X.size, 1.0 - zc)], 1)
    return sheet(z_front), sheet(z_back)


def test_first_layer_visibility_of_two_sheets():
    cam = camera((0.0, 0.0, 1.0), size=32)
    front, back = two_sheets(cam)
    P = np.concatenate([front, back])
    far = np.full((32, 32), np.inf)  # a depth map that sees nothing (e.g. a mean z behind both sheets)
    zb = first_layer_zbuffers(P, [cam], [far])[0]
    vis = visible_in_depth(P, [cam], [zb], 0.002)
    assert vis[:len(front)].all() and not vis[len(front):].any()  # only the front sheet, 2 cm ahead
    # the old depth-map test with this (too deep) depth map calls both sheets visible
    assert visible_in_depth(P, [cam], [far], 0.004).all()
    # the z-buffer is the front sheet's z where the sheets project, the depth map elsewhere
    hit = np.isfinite(zb)
    assert hit.sum() >= 9 and np.allclose(zb[hit], 0.95)  # the sheets span ~4 x 4 pixels
    # a bust 0.9 m from the camera in front of both sheets hides everything
    bust = np.full((32, 32), 0.9)
    zb2 = first_layer_zbuffers(P, [cam], [bust])[0]
    assert np.allclose(zb2, 0.9) and not visible_in_depth(P, [cam], [zb2], 0.002).any()
    # a second camera behind the sheets sees the back sheet only
    cam2 = camera((0.0, 0.0, -1.0), size=32)
    zbs = first_layer_zbuffers(P, [cam, cam2], [far, far])
    vis2 = visible_in_depth(P, [cam, cam2], zbs, 0.002)
    assert vis2.all()
    only_back = visible_in_depth(P, [cam2], zbs[1:], 0.002)
    assert only_back[len(front):].all() and not only_back[:len(front)].any()


def test_surface_recall_precision_on_a_plane():
    cam = camera((0.0, 0.0, 1.0), size=32)
    front, back = two_sheets(cam)
    P = np.concatenate([front, back])
    vis = np.zeros(len(P), bool)
    vis[:len(front)] = True
    # S: the front sheet's plane, half of it (x < 0): recall ~ 0.5 (points within 5 mm of the cut edge count)
    S = trimesh.Trimesh([[-0.03, -0.03, 0.05], [0.0, -0.03, 0.05], [0.0, 0.03, 0.05], [-0.03, 0.03, 0.05]],
                        [[0, 1, 2], [0, 2, 3]], process=False)
    s_pts, _ = trimesh.sample.sample_surface(S, 5000, seed=0)
    rec, prec, d = surface_recall_precision(S, s_pts, P, vis, cKDTree(P), 0.005)
    expected = float(((front[:, 0] <= 0.005)).mean())
    assert rec == pytest.approx(expected) and np.isnan(d[~vis]).all()
    # S's samples: those with x < -0.025 or |y| > 0.025 are farther than 5 mm from every sheet point
    near = (s_pts[:, 0] >= -0.025) & (np.abs(s_pts[:, 1]) <= 0.025)
    assert prec == pytest.approx(near.mean(), abs=0.01)


def test_coarse_table_columns_and_missing_values(tmp_path):
    import json

    rows = [dict(zip(COLUMNS, ("s2", 0.9, 0.95, 2.5, 0.97, 0.1, 12.0, None, 0.96, 0.91))),
            dict(zip(COLUMNS, ("s1", 0.8, 0.9, 3.5, 0.9, 0.2, 20.0, 25.0, 0.9, 0.8)))]
    files = []
    for r in rows:
        f = tmp_path / f"{r['subject']}.json"
        f.write_text(json.dumps(r))
        files.append(f)
    write_coarse_table(files, tmp_path / "c.csv", tmp_path / "c.md", tmp_path / "c.tex")
    import pandas as pd

    df = pd.read_csv(tmp_path / "c.csv")
    assert list(df.columns) == list(COLUMNS) and list(df["subject"]) == ["s1", "s2"]
    assert "–" in (tmp_path / "c.md").read_text() and r"\toprule" in (tmp_path / "c.tex").read_text()
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"subject": "x"}))
    with pytest.raises(ValueError, match="missing key"):
        write_coarse_table([bad], tmp_path / "d.csv", tmp_path / "d.md", tmp_path / "d.tex")


def test_evaluate_coarse_end_to_end_on_a_perfect_backend(tmp_path):
    """A synthetic subject whose grids are its own ground truth: every figure near its ideal, NaN where
    nothing can be measured (no Gabor maps), and the metrics file holds exactly the table's columns."""
    import json

    from hairlib.coarse.evaluate import evaluate_coarse_details, write_metrics
    from hairlib.coarse.grids import save_grid
    from hairlib.io.scene import write_scene
    from hairlib.io.strands import write_strands
    from hairlib.io.strandset import StrandSet
    from hairlib.surface.config import PROFILES
    from hairlib.surface.extract import extract_surface
    from hairlib.surface.isosurface import join_meshes
    from hairlib.surface.visibility import render_first_hit

    # GT: 4000 radial strands from r = 0.1 to 0.12 on the upper hemisphere of a head sphere r = 0.1
    d = on_sphere(8000, 1.0, seed=4)
    d = d[d[:, 1] > 0.05][:4000]
    strands = StrandSet.from_array(np.stack([d * r for r in np.linspace(0.1, 0.12, 6)], 1).astype(np.float32))
    n, half = 64, 0.16
    ax = np.linspace(-half, half, n)
    X = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1)
    r = np.linalg.norm(X, axis=-1)
    cone = 0.05 - X[..., 1] / np.maximum(r, 1e-9)  # the strands' directions: y / r > 0.05
    hair_sdf = np.maximum(np.maximum(r - 0.121, 0.098 - r), cone * r).astype(np.float32)  # GT depth ~ the tips
    beta = (X / np.maximum(r, 1e-9)[..., None]).astype(np.float32)  # radial: the GT tangent
    coarse = tmp_path / "coarse"
    save_grid(coarse / "hair_sdf.npz", hair_sdf, [-half] * 3, [half] * 3, beta)
    save_grid(coarse / "bust_sdf.npz", (r - 0.1).astype(np.float32), [-half] * 3, [half] * 3)
    (coarse / "config.json").write_text(json.dumps({"holdout": [1, 4]}))
    hair_m, bust_m = sdf_mesh(SDFGrid(torch.as_tensor(hair_sdf), torch.full((3,), -half), torch.full((3,), half))), \
        trimesh.creation.icosphere(subdivisions=5, radius=0.1)
    joined, nh = join_meshes(hair_m, bust_m)
    cams = [camera((0.7 * math.sin(a), 0.2, 0.7 * math.cos(a)), size=64, fov=30.0) for a in np.linspace(0, 6.28, 6, False)]
    hm, bm, depths = [], [], []
    for cam in cams:
        face, depth = render_first_hit(joined, cam)
        hm.append(((face >= 0) & (face < nh)).astype(np.float32))
        bm.append((face >= nh).astype(np.float32))
        depths.append(depth)
    scene = tmp_path / "scene"
    write_scene(scene, images=[np.zeros((64, 64, 3), np.uint8)] * 6, cameras=cams, hair_masks=hm, bust_masks=bm,
                scale_mat=np.diag([0.2, 0.2, 0.2, 1.0]))
    (scene / "gt" / "depth").mkdir(parents=True)
    for i, dep in enumerate(depths):
        np.savez(scene / "gt" / "depth" / f"{i:03d}.npz", depth=dep)
    write_strands(scene / "gt" / "strands.hair", strands)
    bust_m.export(scene / "gt" / "bust.obj")
    head = tmp_path / "head"
    head.mkdir()
    np.savez(head / "scalp_uv.npz", vertices=bust_m.vertices, faces=bust_m.faces, uv=np.zeros((len(bust_m.vertices), 2)))
    (head / "transform.json").write_text(json.dumps({"model_to_world": np.eye(4).tolist()}))
    (tmp_path / "surface").mkdir()
    extract_surface(coarse, scene, head, tmp_path / "surface", PROFILES["test"])

    m, details = evaluate_coarse_details(coarse, tmp_path / "surface", scene, None, subject="toy")
    assert list(m) == list(COLUMNS) and m["subject"] == "toy"
    assert details["iou_views"] == ["001", "004"]
    assert m["hair_iou"] > 0.97 and m["bust_iou"] > 0.97  # the GT masks are these meshes' own renders
    assert m["bust_chamfer_mm"] < 0.5
    assert m["coverage"] > 0.99
    assert m["orient_median_deg"] < 3.0
    assert m["surface_recall"] > 0.95 and m["surface_precision"] > 0.9
    assert 0.0 <= m["tightness"] < 0.1
    assert math.isnan(m["gabor_median_deg"])
    assert details["orient_projected_median_deg"] < 3.0  # radial beta against radial strands, per view
    out = write_metrics(m, tmp_path / "eval" / "metrics.json", details)
    saved = json.loads(out.read_text())
    assert list(saved) == list(COLUMNS) and saved["gabor_median_deg"] is None
    assert (tmp_path / "eval" / "metrics_details.json").is_file()
