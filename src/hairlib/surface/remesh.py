"""Automatic remeshing of the kept faces to a configured size, and point sampling on S.

The official pipeline remeshes the visible hair faces by hand in MeshLab to about 10k vertices.
Here it is automatic, by isotropic vertex clustering (Rossignac & Borrel 1993): space is cut into
cubic cells of side h, every vertex moves to the mean of the vertices in its cell, faces are
re-indexed and those that collapsed (two corners in one cell) or duplicate another are dropped.
Why this and not Poisson-disk resampling + reconnection or quadric decimation:

* the cells are uniform, so the result has near-isotropic vertex spacing h whatever the
  marching-cubes tessellation was (sliver triangles of flat crossings disappear);
* h is found by bisection so the vertex count lands within a tolerance of the target: the
  configured size is met automatically, not by hand;
* it is linear in the vertex count, pure numpy (no new dependency: no remeshing library
  installs here, see environment.md), and keeps the faces' winding, hence the outward normals;
* a mean of surface vertices within a cell of side h lies within about h^2 / (8 R) of a surface
  of curvature radius R (sub-millimetre for h ~ 5 mm on a head), well under Stage II's 5 mm scale.

It can merge two sheets closer than h (both sides of a thin lock); S holds only visible faces,
mostly one sheet, and the Chamfer loss only needs points on S.
Meshes coarser than the target are first subdivided (trimesh) to edges under h / 2.
"""

from __future__ import annotations

import math

import numpy as np
import trimesh


def cluster_vertices(mesh: trimesh.Trimesh, cell: float) -> trimesh.Trimesh:
    """One clustering pass with cubic cells of side ``cell`` (scene units); see the module docstring."""
    if not cell > 0:
        raise ValueError(f"surface/remesh.py cluster_vertices: cell must be > 0, got {cell}")
    v = np.asarray(mesh.vertices, np.float64)
    f = np.asarray(mesh.faces, np.int64)
    keys = np.floor((v - v.min(0)) / cell).astype(np.int64)
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    n = int(inv.max()) + 1
    cnt = np.bincount(inv, minlength=n).astype(np.float64)
    nv = np.stack([np.bincount(inv, v[:, a], minlength=n) for a in range(3)], 1) / cnt[:, None]
    nf = inv[f]
    ok = (nf[:, 0] != nf[:, 1]) & (nf[:, 1] != nf[:, 2]) & (nf[:, 0] != nf[:, 2])
    nf = nf[ok]
    _, first = np.unique(np.sort(nf, axis=1), axis=0, return_index=True)
    nf = nf[np.sort(first)]
    out = trimesh.Trimesh(nv, nf, process=False)
    out.remove_unreferenced_vertices()
    return out


def drop_small_components(mesh: trimesh.Trimesh, min_faces: int) -> trimesh.Trimesh:
    """The mesh without connected pieces of fewer than ``min_faces`` faces.

    Pieces are connected through shared VERTICES, not trimesh's ``face_adjacency``: that holds only
    edges with exactly two faces, so on the non-manifold output of :func:`cluster_vertices` (edges of
    3+ faces where a thin lock collapsed) it split whole regions into "small pieces" and dropped
    them (measured in benchmarks/reports/surface_visibility.md)."""
    if min_faces <= 1 or len(mesh.faces) == 0:
        return mesh
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(mesh.faces, np.int64)
    nv = len(mesh.vertices)
    a, b = np.concatenate([f[:, 0], f[:, 1]]), np.concatenate([f[:, 1], f[:, 2]])
    graph = coo_matrix((np.ones(len(a), np.int8), (a, b)), shape=(nv, nv))
    _, vlabel = connected_components(graph, directed=False)
    labels = vlabel[f[:, 0]]
    size = np.bincount(labels)
    keep = size[labels] >= min_faces
    out = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)[keep], process=False)
    out.remove_unreferenced_vertices()
    return out


def remesh_to_size(mesh: trimesh.Trimesh, target_vertices: int, tolerance: float = 0.05,
                   max_steps: int = 40) -> tuple[trimesh.Trimesh, float]:
    """Isotropic remesh of ``mesh`` to about ``target_vertices`` vertices (module docstring).

    Returns:
        the remeshed mesh and the cell size h used (scene units).
    Raises:
        ValueError: an empty mesh or a target below 4.
    """
    if len(mesh.faces) == 0:
        raise ValueError("surface/remesh.py remesh_to_size: the mesh has no faces")
    if target_vertices < 4:
        raise ValueError(f"surface/remesh.py remesh_to_size: target_vertices must be >= 4, got {target_vertices}")
    area = float(mesh.area)
    # equilateral triangles of side h hold 2 / (sqrt(3) h^2) vertices per unit area
    h0 = math.sqrt(2.0 * area / (math.sqrt(3.0) * target_vertices))
    src = mesh
    if len(mesh.vertices) < 2 * target_vertices:
        v, f = trimesh.remesh.subdivide_to_size(np.asarray(mesh.vertices), np.asarray(mesh.faces), max_edge=h0 / 3)
        src = trimesh.Trimesh(v, f, process=False)
        src.merge_vertices()
    lo, hi = math.log(h0 / 8), math.log(h0 * 8)
    best, best_h, best_err = None, h0, math.inf
    for _ in range(max_steps):
        h = math.exp(0.5 * (lo + hi))
        out = cluster_vertices(src, h)
        n = len(out.vertices)
        err = abs(n - target_vertices) / target_vertices
        if err < best_err:
            best, best_h, best_err = out, h, err
        if err <= tolerance:
            break
        if n > target_vertices:
            lo = math.log(h)
        else:
            hi = math.log(h)
    assert best is not None
    return best, best_h


def sample_points(mesh: trimesh.Trimesh, count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``count`` points uniformly by area on ``mesh`` and the unit normal of the face each lies on.

    Returns:
        points (count, 3) float32 and normals (count, 3) float32 (outwards for marching-cubes
        meshes of :mod:`hairlib.surface.isosurface`), world frame.
    """
    if len(mesh.faces) == 0:
        raise ValueError("surface/remesh.py sample_points: the mesh has no faces")
    pts, face = trimesh.sample.sample_surface(mesh, int(count), seed=seed)
    normals = np.asarray(mesh.face_normals)[face]
    return pts.astype(np.float32), normals.astype(np.float32)
