"""Signed distance, inside tests and push-out against a closed bust mesh (metres).

:class:`BustCollider` keeps dense surface samples (every vertex plus every face
centroid, ~2.5 mm apart on the template) with smooth (interpolated vertex) normals
in a KD-tree. Near the surface (< ``near``) the signed distance is the point-to-plane
distance to the nearest sample's tangent plane (accurate to well under a millimetre on a
smooth bust); farther it is the Euclidean distance to that sample.

Signs away from the surface come from an occupancy table: rays cast down vertical columns
(every ``COLUMN_STEP``) record where they cross the mesh, and the parity of the crossings
above a point says whether it is inside; this is exact for points farther from the
surface than the column spacing, which is why the KD-tree is only trusted within that
range. Points within ``tol`` of the surface are settled by trimesh's ray-parity
``contains`` (embree). KD queries may be bounded (``bound``): points with no sample within
it get ``+-bound`` (a lower bound on the distance), which keeps queries fast far away.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

COLUMN_STEP = 0.003  # metres between occupancy columns
_BARY = np.array([[1 / 3, 1 / 3, 1 / 3]])  # extra samples per face (centroids)


class BustCollider:
    """Collision queries against a watertight, outward-oriented triangle mesh.

    Args:
        vertices: (V, 3) metres.
        faces: (F, 3) int, counter-clockwise seen from outside.
        near: distance (metres) under which the point-to-plane distance is used.
        tol: inside tests settle points with |signed distance| < tol (metres) by exact ray
            parity.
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
        samples = np.concatenate([vertices, np.einsum("bk,fkc->fbc", _BARY, vertices[faces]).reshape(-1, 3)])
        normals = np.concatenate([vn, np.einsum("bk,fkc->fbc", _BARY, vn[faces]).reshape(-1, 3)])
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        self.samples, self.normals = samples, normals
        self.tree = cKDTree(samples, balanced_tree=False, compact_nodes=False)
        self._coarse = np.arange(0, len(samples), 16)
        self.coarse_tree = cKDTree(samples[self._coarse], balanced_tree=False, compact_nodes=False)
        self._build_columns()

    # ---------------------------------------------------------- occupancy
    def _build_columns(self) -> None:
        lo, hi = self.mesh.bounds
        self._col_lo = lo[:2] - COLUMN_STEP + np.array([1.3e-5, 0.7e-5])  # avoid grazing vertex rows
        n = np.ceil((hi[:2] - self._col_lo) / COLUMN_STEP).astype(int) + 2
        gx, gy = np.meshgrid(np.arange(n[0]), np.arange(n[1]), indexing="ij")
        xy = self._col_lo + COLUMN_STEP * np.stack([gx.ravel(), gy.ravel()], 1)
        origins = np.concatenate([xy, np.full((len(xy), 1), hi[2] + 0.05)], 1)
        loc, ray, _ = self.mesh.ray.intersects_location(origins, np.tile([0.0, 0.0, -1.0], (len(xy), 1)), multiple_hits=True)
        counts = np.bincount(ray, minlength=len(xy))
        order = np.lexsort((-loc[:, 2], ray))
        width = max(int(counts.max()) if counts.size else 0, 1)
        table = np.full((len(xy), width), -np.inf)
        start = np.concatenate([[0], np.cumsum(counts)[:-1]])
        rank = np.arange(len(ray)) - np.repeat(start, counts)
        table[ray[order], rank] = loc[order, 2]
        self._col_shape, self._col_z, self._col_ok = n, table, counts % 2 == 0

    def _occupied(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool inside-by-column-parity, exact for points > COLUMN_STEP from the surface."""
        ij = np.rint((points[:, :2] - self._col_lo) / COLUMN_STEP).astype(np.int64)
        valid = np.all((ij >= 0) & (ij < self._col_shape), axis=1)
        out = np.zeros(len(points), bool)
        col = ij[valid, 0] * self._col_shape[1] + ij[valid, 1]
        above = (self._col_z[col] > points[valid, 2:3]).sum(1)
        inside = above % 2 == 1
        bad = ~self._col_ok[col]
        if bad.any():  # a grazing column: ask the exact test
            inside[bad] = self.mesh.contains(points[valid][bad])
        out[valid] = inside
        return out

    # ------------------------------------------------------------ queries
    def query(self, points: np.ndarray, bound: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (N,) metres (negative inside) and outward normal (N, 3) of the nearest sample.

        Args:
            points: (N, 3) metres.
            bound: if given (>= 2 * COLUMN_STEP), points with no surface sample within it get
                ``+-bound`` and a zero normal (fast); else their distance comes from a sparse
                sample set (approximate, slower).
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(points) == 0:
            return np.zeros(0), np.zeros((0, 3))
        if bound is not None and bound < 2 * COLUMN_STEP:
            raise ValueError(f"hairlib.synth.collision: bound must be >= {2 * COLUMN_STEP} m, got {bound}")
        far_r = 2 * COLUMN_STEP if bound is None else bound
        dist, idx = self.tree.query(points, distance_upper_bound=far_r)
        hit = np.isfinite(dist)
        sd = np.zeros(len(points))
        n = np.zeros((len(points), 3))
        h = np.flatnonzero(hit)
        n[h] = self.normals[idx[h]]
        plane = np.einsum("nc,nc->n", points[h] - self.samples[idx[h]], n[h])
        sign = np.where(plane < 0, -1.0, 1.0)
        close = dist[h] < self.near
        sd[h] = np.where(close, plane, sign * dist[h])
        deepish = h[~close & (dist[h] > 2 * COLUMN_STEP)]  # beyond the columns' resolution: trust parity
        if deepish.size:
            sd[deepish] = np.where(self._occupied(points[deepish]), -dist[deepish], dist[deepish])
        miss = np.flatnonzero(~hit)
        if miss.size:
            occ = self._occupied(points[miss])
            if bound is None:
                dm, ci = self.coarse_tree.query(points[miss])
                n[miss] = self.normals[self._coarse[ci]]
            else:
                dm = np.full(miss.size, bound)
            sd[miss] = np.where(occ, -dm, dm)
        return sd, n

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) signed distance to the surface, metres, negative inside (approximate beyond 6 mm)."""
        return self.query(points)[0]

    def inside(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: inside the mesh (exact ray parity for points within ``tol`` of the surface)."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        sd, _ = self.query(points, bound=2 * COLUMN_STEP)
        out = sd < 0
        amb = np.flatnonzero(np.abs(sd) < self.tol)
        if amb.size:
            out[amb] = self.mesh.contains(points[amb])
        return out

    @staticmethod
    def _margins(margin: float | np.ndarray, n: int) -> np.ndarray:
        m = np.full(n, float(margin)) if np.ndim(margin) == 0 else np.asarray(margin, dtype=np.float64).reshape(-1)
        if len(m) != n or (m < 0).any() or (m > 0.05).any():
            raise ValueError(f"hairlib.synth.collision: margin must be in [0, 0.05] m, a float or one per point ({n})")
        return m

    def push_out(self, points: np.ndarray, margin: float | np.ndarray = 0.0015, iterations: int = 3) -> np.ndarray:
        """Move points closer than ``margin`` (or inside) to ``margin`` outside along the normal.

        Args:
            points: (N, 3) metres (any leading shape (..., 3) is accepted and kept).
            margin: target clearance, metres, in [0, 0.05]: a float or one value per point (N,).
        Returns:
            array of the input's shape; points already farther than ``margin`` are unchanged.
        """
        shape = np.shape(points)
        p = np.array(points, dtype=np.float64).reshape(-1, 3)
        m = self._margins(margin, len(p))
        self._push(p, m, iterations)
        return p.reshape(shape)

    def _push(self, p: np.ndarray, m: np.ndarray, iterations: int) -> np.ndarray:
        """In-place push-out; returns the indices of the points that were moved."""
        active = np.arange(len(p))
        moved = []
        bound = max(2 * COLUMN_STEP, float(m.max(initial=0.0)) + COLUMN_STEP)
        for _ in range(iterations):
            sd, n = self.query(p[active], bound=bound)
            hit = sd < m[active]
            deep = hit & ~np.any(n != 0, axis=1)  # inside and beyond the bound: use the sparse normals
            if deep.any():
                sd[deep], n[deep] = self.query(p[active[deep]])
            if not hit.any():
                break
            active = active[hit]
            moved.append(active)
            p[active] += (m[active] - sd[hit])[:, None] * n[hit]
        return np.unique(np.concatenate(moved)) if moved else np.zeros(0, np.int64)

    def ensure_outside(self, points: np.ndarray, margin: float | np.ndarray = 0.0015, max_rounds: int = 4) -> np.ndarray:
        """:meth:`push_out`, then fix any point still :meth:`inside` via the exact closest point.

        Args:
            points: (N, 3) metres. margin: as in :meth:`push_out`.
        Returns:
            (N, 3) float64 with no point inside the mesh (RuntimeError if some point cannot
            be resolved in ``max_rounds`` rounds).
        """
        p = np.array(points, dtype=np.float64).reshape(-1, 3)
        m = self._margins(margin, len(p))
        moved = self._push(p, m, 3)
        # unmoved points had sd >= margin; only those under tol can still be ambiguous
        check = np.union1d(moved, np.flatnonzero(m < self.tol))
        for _ in range(max_rounds):
            if check.size == 0:
                return p
            bad = check[self.inside(p[check])]
            if bad.size == 0:
                return p
            closest, _, tri = trimesh.proximity.closest_point(self.mesh, p[bad])
            p[bad] = closest + (m[bad] + 1e-4)[:, None] * self.mesh.face_normals[tri]
            m[bad] *= 1.5
            check = bad
        raise RuntimeError("hairlib.synth.collision: could not push every point out of the bust")
