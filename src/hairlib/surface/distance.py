"""Exact point-to-mesh distances without trimesh's ``closest_point`` (FINDINGS: it can raise
MemoryError for points far from the surface).

A KD-tree over dense area-uniform samples of the mesh gives, for every query point, the ``k``
nearest samples; the faces those samples lie on are the candidate faces, and the exact
point-triangle distance (``trimesh.triangles.closest_point``, vectorised) to each candidate is
taken, keeping the smallest. With samples spaced s apart, the true nearest face is among the
candidates unless the point sits in a region where k samples of other faces are nearer than any
of its nearest face's -- rare for k = 8 and s well under the distances of interest; the result
is then an upper bound that is still within about s of the truth.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree


class MeshDistance:
    """Unsigned distance to a triangle mesh (world units of the mesh).

    Args:
        mesh: the triangle mesh.
        spacing: target sample spacing on the surface (same units); the sample count is
            area / spacing^2, clipped to [min_samples, max_samples].
        k: candidate samples per query.
        seed: sampling seed.
    """

    def __init__(self, mesh: trimesh.Trimesh, spacing: float = 0.001, k: int = 8, seed: int = 0,
                 min_samples: int = 20_000, max_samples: int = 2_000_000) -> None:
        if len(mesh.faces) == 0:
            raise ValueError("surface/distance.py MeshDistance: the mesh has no faces")
        n = int(np.clip(float(mesh.area) / spacing**2, min_samples, max_samples))
        pts, face = trimesh.sample.sample_surface(mesh, n, seed=seed)
        # every face contributes at least its centroid, so small faces are never missing candidates
        pts = np.concatenate([pts, mesh.triangles_center])
        face = np.concatenate([face, np.arange(len(mesh.faces))])
        self.triangles = np.asarray(mesh.triangles, np.float64)
        self.face = face
        self.tree = cKDTree(pts)
        self.k = int(k)

    def __call__(self, points: np.ndarray, chunk: int = 50_000, workers: int = 1) -> np.ndarray:
        """(N,) distances of (N, 3) points to the mesh."""
        P = np.asarray(points, np.float64).reshape(-1, 3)
        out = np.empty(len(P))
        for s in range(0, len(P), chunk):
            p = P[s:s + chunk]
            _, idx = self.tree.query(p, k=self.k, workers=workers)
            idx = np.asarray(idx).reshape(len(p), -1)
            cand = self.face[idx]  # (n, k)
            tri = self.triangles[cand.reshape(-1)]
            q = np.repeat(p, cand.shape[1], axis=0)
            c = trimesh.triangles.closest_point(tri, q)
            out[s:s + chunk] = np.linalg.norm(c - q, axis=1).reshape(len(p), -1).min(1)
        return out
