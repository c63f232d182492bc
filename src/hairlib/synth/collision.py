"""Signed distance, inside tests and push-out against a closed bust mesh (metres).

:class:`BustCollider` keeps dense surface samples (every vertex plus four barycentric
points per face, ~1.5 mm apart on the template) with smooth (interpolated vertex) normals
in a KD-tree. Near the surface the signed distance is the point-to-plane distance to the
nearest sample's tangent plane (accurate to well under a millimetre on a smooth bust);
farther away it is the Euclidean distance to that sample, signed by the normal. Inside
tests settle points within ``tol`` of the surface with trimesh's ray-parity ``contains``
(embree), so they are exact where the KD-tree sign could be ambiguous.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

_BARY = np.array([[1 / 3, 1 / 3, 1 / 3], [2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]])


class BustCollider:
    """Collision queries against a watertight, outward-oriented triangle mesh.

    Args:
        vertices: (V, 3) metres.
        faces: (F, 3) int, counter-clockwise seen from outside.
        near: distance (metres) under which the point-to-plane distance is used.
        tol: inside tests settle points with |signed distance| < tol (metres) by exact ray
            parity; beyond it the KD-tree sign is used.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, near: float = 0.003, tol: float = 0.001) -> None:
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) < 4:
            raise ValueError(f"hairlib.synth.collision: vertices must be (V, 3), got {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3 or faces.size == 0 or faces.min() < 0 or faces.max() >= len(vertices):
            raise ValueError(f"hairlib.synth.collision: faces must be (F, 3) indices into {len(vertices)} vertices")
        self.mesh = trimesh.Trimesh(vertices, faces, process=False)
        if self.mesh.volume <= 0:
            raise ValueError("hairlib.synth.collision: mesh has non-positive signed volume (inward faces?)")
        self.near, self.tol = float(near), float(tol)
        vn = np.asarray(self.mesh.vertex_normals, dtype=np.float64)
        tri_p, tri_n = vertices[faces], vn[faces]  # (F, 3, 3)
        samples = np.concatenate([vertices, np.einsum("bk,fkc->fbc", _BARY, tri_p).reshape(-1, 3)])
        normals = np.concatenate([vn, np.einsum("bk,fkc->fbc", _BARY, tri_n).reshape(-1, 3)])
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        self.samples, self.normals = samples, normals
        self.tree = cKDTree(samples)

    def query(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (N,) metres (negative inside) and outward normal (N, 3) of the nearest sample."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(points) == 0:
            return np.zeros(0), np.zeros((0, 3))
        dist, idx = self.tree.query(points, workers=-1)
        n = self.normals[idx]
        plane = np.einsum("nc,nc->n", points - self.samples[idx], n)
        sd = np.where(dist < self.near, plane, np.where(plane < 0, -dist, dist))
        return sd, n

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) signed distance to the surface, metres, negative inside."""
        return self.query(points)[0]

    def inside(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: inside the mesh (ray parity for points within ``tol`` of the surface)."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        sd, _ = self.query(points)
        out = sd < 0
        amb = np.flatnonzero(np.abs(sd) < self.tol)
        if amb.size:
            out[amb] = self.mesh.contains(points[amb])
        return out

    def push_out(self, points: np.ndarray, margin: float = 0.0015, iterations: int = 3) -> np.ndarray:
        """Move points closer than ``margin`` (or inside) to ``margin`` outside along the normal.

        Args:
            points: (N, 3) metres (any leading shape (..., 3) is accepted and kept).
            margin: target clearance, metres (>= 0).
        Returns:
            array of the input's shape; points already farther than ``margin`` are unchanged.
        """
        if margin < 0:
            raise ValueError(f"hairlib.synth.collision: margin must be >= 0, got {margin}")
        shape = np.shape(points)
        p = np.array(points, dtype=np.float64).reshape(-1, 3)
        active = np.arange(len(p))
        for _ in range(iterations):
            sd, n = self.query(p[active])
            hit = sd < margin
            if not hit.any():
                break
            active = active[hit]
            p[active] += (margin - sd[hit])[:, None] * n[hit]
        return p.reshape(shape)

    def ensure_outside(self, points: np.ndarray, margin: float = 0.0015, max_rounds: int = 4) -> np.ndarray:
        """:meth:`push_out`, then fix any point still :meth:`inside` via the exact closest point.

        Returns (N, 3) float64 with no point inside the mesh (ray-parity test) unless a point
        cannot be resolved in ``max_rounds`` rounds (then RuntimeError).
        """
        p = self.push_out(points, margin).reshape(-1, 3)
        for _ in range(max_rounds):
            bad = np.flatnonzero(self.inside(p))
            if bad.size == 0:
                return p
            closest, _, tri = trimesh.proximity.closest_point(self.mesh, p[bad])
            p[bad] = closest + (margin + 1e-4) * self.mesh.face_normals[tri]
            margin *= 1.5
        if self.inside(p).any():
            raise RuntimeError("hairlib.synth.collision: could not push every point out of the bust")
        return p
