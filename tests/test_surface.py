"""Visible hair surface (hairlib.surface): marching cubes, visibility, remesh, scalp cut, end to end,
on analytic spheres with known answers."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import trimesh

from hairlib.coarse.grids import SDFGrid, save_grid
from hairlib.geometry.rigs import intrinsics, look_at
from hairlib.io.scene_types import Camera
from hairlib.surface.config import PROFILES, SurfaceConfig
from hairlib.surface.isosurface import join_meshes, sdf_mesh
from hairlib.surface.remesh import cluster_vertices, drop_small_components, remesh_to_size, sample_points
from hairlib.surface.scalp import cut_scalp
from hairlib.surface.visibility import render_first_hit, seen_by_camera, top_cameras, view_counts


def sphere_grid(center=(0.0, 0.0, 0.0), radius=0.1, n=48, half=0.16) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    c = np.asarray(center, float)
    lo, hi = c - half, c + half
    ax = [np.linspace(lo[a], hi[a], n) for a in range(3)]
    X = np.stack(np.meshgrid(*ax, indexing="ij"), -1)
    return (np.linalg.norm(X - c, axis=-1) - radius).astype(np.float32), lo, hi


def to_grid(sdf, lo, hi) -> SDFGrid:
    return SDFGrid(torch.as_tensor(sdf), torch.as_tensor(lo, dtype=torch.float32), torch.as_tensor(hi, dtype=torch.float32))


def camera_at(pos, target=(0.0, 0.0, 0.0), size=64, fov=40.0) -> Camera:
    R, t = look_at(np.asarray(pos, float), np.asarray(target, float), np.array([0.0, 1.0, 0.0])
                   if abs(np.asarray(pos, float)[1]) < 0.9 * np.linalg.norm(pos) else np.array([0.0, 0.0, 1.0]))
    return Camera(intrinsics(size, size, fov), R, t, size, size)


def test_sdf_mesh_is_the_sphere_with_outward_normals():
    mesh = sdf_mesh(to_grid(*sphere_grid(radius=0.1)))
    r = np.linalg.norm(mesh.vertices, axis=1)
    assert np.abs(r - 0.1).max() < 0.002  # a fraction of the 6.8 mm voxel
    c = mesh.triangles_center
    assert (np.einsum("nc,nc->n", mesh.face_normals, c) > 0).mean() > 0.99
    assert mesh.volume > 0  # consistently outward winding


def test_sdf_mesh_without_crossing_raises():
    sdf, lo, hi = sphere_grid()
    with pytest.raises(ValueError, match="never crosses"):
        sdf_mesh(to_grid(np.abs(sdf) + 0.01, lo, hi), name="hair")


def test_seen_by_camera_matches_the_sphere_horizon():
    mesh = sdf_mesh(to_grid(*sphere_grid(radius=0.1, n=40)))
    C = np.array([0.0, 0.0, 0.6])
    seen = seen_by_camera(mesh.vertices, mesh, camera_at(C, size=128), eps=1e-3)
    # on a sphere of radius r about 0, p is visible from C iff p . C > r^2
    truth = mesh.vertices @ C > 0.1**2
    margin = np.abs(mesh.vertices @ C - 0.1**2) > 0.003  # leave out the horizon band
    assert (seen[margin] == truth[margin]).mean() > 0.995
    assert 0.3 < seen.mean() < 0.5  # the cap nearer than the horizon is 41 % of a sphere seen from 6 r


def test_occluder_hides_vertices_and_frustum_is_respected():
    hair = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    wall = trimesh.creation.box(extents=(0.5, 0.5, 0.01))
    wall.apply_translation((0.0, 0.0, 0.3))  # between the camera at z = 0.6 and the sphere
    joined, n_hair_faces = join_meshes(hair, wall)
    assert n_hair_faces == len(hair.faces)
    cam = camera_at((0.0, 0.0, 0.6), size=128)
    assert seen_by_camera(hair.vertices, hair, cam, 1e-3).any()
    assert not seen_by_camera(hair.vertices, joined, cam, 1e-3).any()
    narrow = camera_at((0.0, 0.0, 0.6), size=128, fov=2.0)  # sees only the middle of the sphere
    s = seen_by_camera(hair.vertices, hair, narrow, 1e-3)
    assert 0 < s.sum() < 10


def test_view_counts_and_keep_rule():
    from hairlib.surface.extract import keep_visible

    hair = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    bust = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    bust.apply_translation((0.0, -0.3, 0.0))  # away from the hair
    cams = [camera_at(p, size=128) for p in ((0, 0, 0.6), (0.6, 0, 0), (0, 0, -0.6), (-0.6, 0, 0))]
    counts = view_counts(hair.vertices, hair, cams, 1e-3)
    assert counts.max() <= 2  # four cameras on a ring: no point of a sphere is seen by three
    kept, c2 = keep_visible(hair, bust, cams, min_views=1, eps=1e-3)
    assert np.array_equal(c2, counts)
    assert len(kept.faces) > 0 and (np.abs(kept.vertices[:, 1]) < 0.1).all()
    kept0, _ = keep_visible(hair, bust, cams, min_views=2, eps=1e-3)
    assert len(kept0.faces) == 0  # "more than two views": nothing
    # 'any': also the faces with one or two kept corners (the rim of the kept region), a superset
    kept_any, _ = keep_visible(hair, bust, cams, min_views=1, eps=1e-3, keep_faces="any")
    seen = counts > 1
    f = np.asarray(hair.faces)
    assert len(kept_any.faces) == int(seen[f].any(1).sum()) > len(kept.faces) == int(seen[f].all(1).sum())
    with pytest.raises(ValueError, match="surface.keep_faces"):
        keep_visible(hair, bust, cams, min_views=1, eps=1e-3, keep_faces="some")


def test_top_cameras_look_down_and_hold_the_sphere():
    c = np.array([0.1, 0.2, -0.3])
    up, fwd = np.array([0.0, 0.0, 1.0]), np.array([0.0, -1.0, 0.0])  # a +Z-up, face-towards--Y frame
    cams = top_cameras(c, 0.25, up, fwd, (80.0, 90.0, 100.0), distance=2.0, size=64)
    assert len(cams) == 3
    for cam, e in zip(cams, (80.0, 90.0, 100.0)):
        d = cam.center - c
        assert np.isclose(np.linalg.norm(d), 0.5)
        assert np.isclose(d @ up / 0.5, np.sin(np.radians(e)), atol=1e-9)
        uv, z = cam.project(c[None])
        assert np.allclose(uv[0], (31.5, 31.5)) and z[0] > 0
        # the sphere's extreme points stay in the image
        for a in np.eye(3):
            uv, _ = cam.project((c + 0.25 * a)[None])
            assert (uv >= 0).all() and (uv <= 63).all()
    assert np.dot(cams[0].center - c, fwd) > 0 > np.dot(cams[2].center - c, fwd)  # 80 in front, 100 behind


def test_render_first_hit_depth_of_a_sphere():
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.1)
    cam = camera_at((0.0, 0.0, 0.6), size=64)
    face, depth = render_first_hit(mesh, cam)
    assert face.shape == (64, 64) and face[32, 32] >= 0 and face[0, 0] == -1
    assert abs(depth[32, 32] - 0.5) < 0.002  # the sphere's front point is 0.6 - 0.1 from the camera


def test_remesh_hits_the_target_on_the_surface_with_winding_kept():
    mesh = sdf_mesh(to_grid(*sphere_grid(radius=0.1, n=64)))
    out, h = remesh_to_size(mesh, 800, tolerance=0.05)
    assert abs(len(out.vertices) - 800) <= 40
    r = np.linalg.norm(out.vertices, axis=1)
    assert np.abs(r - 0.1).max() < 0.004
    assert (np.einsum("nc,nc->n", out.face_normals, out.triangles_center) > 0).mean() > 0.98
    # isotropy: edge lengths concentrate around the cell size
    e = out.edges_unique_length
    assert np.median(e) == pytest.approx(h, rel=0.5) and np.percentile(e, 95) < 3 * h
    # a coarse mesh is subdivided first, so the target is reached from below too
    small = trimesh.creation.icosphere(subdivisions=1, radius=0.1)
    up, _ = remesh_to_size(small, 600)
    assert abs(len(up.vertices) - 600) <= 30


def test_cluster_and_small_components():
    a = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    speck = trimesh.Trimesh([[1, 1, 1], [1.01, 1, 1], [1, 1.01, 1]], [[0, 1, 2]])
    both = trimesh.util.concatenate([a, speck])
    assert len(drop_small_components(both, 5).faces) == len(a.faces)
    # two fans of 8 faces joined only along one edge held by a third face too (non-manifold, as
    # clustering leaves them) and at a vertex: one piece of 18 faces, kept whole with min_faces 10 (trimesh's
    # face_adjacency, two faces per edge only, splits it into pieces of 8, 8, 1 and 1)
    ring = [[np.cos(t), np.sin(t), 0.0] for t in np.linspace(0, np.pi, 9)]
    v = np.array([[0.0, 0, 0]] + ring + [[0.0, 0, 1.0]] + [[np.cos(t), np.sin(t), 2.0] for t in np.linspace(0, np.pi, 9)]
                 + [[0.0, 0, 2.0], [0.0, 0.0, -1.0]])
    fan1 = [[0, i, i + 1] for i in range(1, 9)]
    fan2 = [[19, 10 + i, 11 + i] for i in range(0, 8)] + [[0, 1, 10]]  # face [0, 1, 10] links the fans
    extra = [[0, 1, 20]]  # a third face on edge (0, 1)
    nm = trimesh.Trimesh(v, fan1 + fan2 + extra, process=False)
    assert len(drop_small_components(nm, 10).faces) == len(nm.faces)
    c = cluster_vertices(a, 0.5)  # a cell larger than the sphere: everything collapses
    assert len(c.faces) == 0


def test_sample_points_on_surface_with_normals():
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.1)
    p, n = sample_points(mesh, 2000, seed=3)
    assert p.shape == (2000, 3) and p.dtype == np.float32 and n.shape == (2000, 3)
    assert np.abs(np.linalg.norm(p, axis=1) - 0.1).max() < 0.002
    assert (np.einsum("nc,nc->n", n, p) > 0).all()
    p2, _ = sample_points(mesh, 2000, seed=3)
    assert np.array_equal(p, p2)


def test_cut_scalp_keeps_faces_under_the_hair():
    scalp = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    uv = np.random.default_rng(0).random((len(scalp.vertices), 2))
    hair = to_grid(*sphere_grid(center=(0.0, 0.1, 0.0), radius=0.08, half=0.2))  # over the top of the "head"
    cut = cut_scalp(np.asarray(scalp.vertices), np.asarray(scalp.faces), uv, hair, distance=0.01)
    f = np.linalg.norm(scalp.vertices - [0.0, 0.1, 0.0], axis=1) - 0.08
    assert set(cut.vertex_idx) <= set(np.flatnonzero(f < 0.01 + 1e-3))
    assert len(cut.faces) > 0 and (cut.vertices[:, 1] > 0).all()
    assert np.array_equal(cut.uv, uv[cut.vertex_idx])
    assert np.allclose(cut.vertices, scalp.vertices[cut.vertex_idx])
    with pytest.raises(ValueError, match="no scalp face"):
        far = to_grid(*sphere_grid(center=(2.0, 2.0, 2.0), radius=0.05))
        cut_scalp(np.asarray(scalp.vertices), np.asarray(scalp.faces), uv, far, distance=0.01)


def test_config_profiles_and_validation():
    from hairlib.profiles import stage_config

    assert PROFILES["paper"].min_views == 2 and PROFILES["paper"].top_cameras == 3
    assert PROFILES["paper"].remesh == "cluster" and PROFILES["paper"].keep_faces == "all"
    assert PROFILES["preview"].min_views == 0 and PROFILES["preview"].keep_faces == "any"
    with pytest.raises(ValueError, match="surface.keep_faces"):
        SurfaceConfig(keep_faces="some").validate()
    assert PROFILES["paper"].scalp_distance == 0.07
    cfg = stage_config("surface", "test", {"num_points": 123})
    assert cfg.num_points == 123
    with pytest.raises(ValueError, match="surface.top_cameras"):
        SurfaceConfig(top_cameras=5).validate()


def test_extract_surface_end_to_end(tmp_path):
    """A hair cap over a bust sphere seen by a ring of 8 cameras + 3 top cameras: S is the cap's visible
    outside, the bust hides the inside, points lie on the hair sphere, the scalp cut is under the hair."""
    from hairlib.io.scene import write_scene
    from hairlib.pipeline.surface import visible_surface

    # hair: a shell (outer radius 0.11) on the upper half of a head sphere of radius 0.09
    n, half = 56, 0.16
    ax = np.linspace(-half, half, n)
    X = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1)
    r = np.linalg.norm(X, axis=-1)
    shell = np.maximum(r - 0.11, 0.085 - r)
    hair_sdf = np.maximum(shell, -X[..., 1]).astype(np.float32)  # y >= 0 only
    bust_sdf = (r - 0.09).astype(np.float32)
    coarse = tmp_path / "coarse"
    save_grid(coarse / "hair_sdf.npz", hair_sdf, [-half] * 3, [half] * 3)
    save_grid(coarse / "bust_sdf.npz", bust_sdf, [-half] * 3, [half] * 3)
    cams = []
    for k in range(8):
        a = 2 * np.pi * k / 8
        cams.append(camera_at((0.6 * np.sin(a), 0.05, 0.6 * np.cos(a)), size=64))
    S = np.diag([0.2, 0.2, 0.2, 1.0])
    write_scene(tmp_path / "scene", images=[np.zeros((64, 64, 3), np.uint8)] * 8, cameras=cams, scale_mat=S)
    head = tmp_path / "head"
    head.mkdir()
    scalp = trimesh.creation.icosphere(subdivisions=3, radius=0.09)
    np.savez(head / "scalp_uv.npz", vertices=scalp.vertices, faces=scalp.faces,
             uv=np.zeros((len(scalp.vertices), 2)))
    (head / "transform.json").write_text(json.dumps({"model_to_world": np.eye(4).tolist(), "scene_to_metres": 1.0,
                                                     "scene_units": "m"}))
    cfg = PROFILES["test"]
    out = visible_surface(coarse, tmp_path / "scene", head, tmp_path / "surface", cfg)
    for name in ("visible_hair.ply", "points.npz", "scalp.obj", "config.json", "metrics.json"):
        assert (out / name).is_file(), name
    m = json.loads((out / "metrics.json").read_text())
    assert m["top_views"] == 3 and m["training_views"] == 8
    assert cfg.remesh == "none" and m["surface_vertices"] <= m["kept_vertices"]  # the kept faces themselves
    from dataclasses import replace

    cl = replace(cfg, remesh="cluster")
    mc = json.loads((visible_surface(coarse, tmp_path / "scene", head, tmp_path / "surface_cl", cl)
                     / "metrics.json").read_text())
    assert abs(mc["surface_vertices"] - cl.target_vertices) <= cl.target_tolerance * cl.target_vertices + 1
    with np.load(out / "points.npz") as z:
        p, nr = z["points"], z["normals"]
    assert p.shape == (cfg.num_points, 3) and p.dtype == np.float32
    rp = np.linalg.norm(p, axis=1)
    assert np.median(np.abs(rp - 0.11)) < 0.003  # the outside of the shell, not its hidden inside (0.085)
    assert (rp > 0.095).mean() > 0.97
    assert (np.einsum("nc,nc->n", nr, p) > 0).mean() > 0.9  # outward normals
    sc = trimesh.load(out / "scalp.obj", process=False)
    # the scalp cut: within 0.07 * 0.2 = 14 mm of the hair, i.e. the upper half of the head sphere
    assert m["scalp_distance_scene_units"] == pytest.approx(0.014)
    assert (np.asarray(sc.vertices)[:, 1] > -0.02).all() and len(sc.faces) < len(scalp.faces)
