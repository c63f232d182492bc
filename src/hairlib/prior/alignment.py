"""Strand alignment to the scalp's TBN frames (supplement, "USC-HairSalon").

Every scalp face f of the (shaped) head mesh gets an orthonormal right-handed frame:

* normal n_f: the face normal of the head mesh (outward, FLAME frame);
* tangent t_f: the direction in which the scalp UV coordinate u grows on the face
  (dP/du of the face's linear UV map), projected to the face plane and normalised;
* bitangent b_f = n_f x t_f, so that (t, b, n) is right-handed (t x b = n).

A strand is expressed in the frame of the scalp face closest to its root, with the root
at the origin: local = R_f (p - root), rows of R_f being (t_f, b_f, n_f). So local x is
along +u, local z along the outward normal, and all coordinates stay in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from hairlib.head.model import HeadModel

_CANDIDATES = 8  # nearest face centroids tested exactly per root


@dataclass
class ScalpFrames:
    """TBN frames of the scalp faces of one head mesh.

    Attributes:
        face_ids: (Fs,) int64 indices into ``head.f`` of the scalp faces.
        triangles: (Fs, 3, 3) float64 triangle corners, metres, FLAME frame.
        centroids: (Fs, 3) float64 face centroids, metres.
        tangents, bitangents, normals: (Fs, 3) float64 unit vectors t, b, n.
    """

    face_ids: np.ndarray
    triangles: np.ndarray
    centroids: np.ndarray
    tangents: np.ndarray
    bitangents: np.ndarray
    normals: np.ndarray

    def __post_init__(self) -> None:
        self._tree = cKDTree(self.centroids)
        self._lut = np.full(int(self.face_ids.max(initial=-1)) + 2, -1, dtype=np.int64)
        self._lut[self.face_ids] = np.arange(len(self.face_ids))

    @property
    def rotations(self) -> np.ndarray:
        """(Fs, 3, 3) world-to-local rotations, rows (t, b, n)."""
        return np.stack([self.tangents, self.bitangents, self.normals], axis=1)

    def rows(self, face_idx: np.ndarray) -> np.ndarray:
        """Rows into this table of ``face_idx`` (indices into ``head.f``); ValueError if not scalp faces."""
        face_idx = np.asarray(face_idx, dtype=np.int64).reshape(-1)
        rows = self._lut[np.clip(face_idx, -1, len(self._lut) - 1)]
        bad = (face_idx < 0) | (face_idx >= len(self._lut) - 1) | (rows < 0)
        if bad.any():
            raise ValueError(f"prior/alignment.py: face index {int(face_idx[bad][0])} is not a scalp face")
        return rows

    def closest_faces(self, points: np.ndarray) -> np.ndarray:
        """(N,) indices into ``head.f`` of the scalp face closest to each (N, 3) point (metres)."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(points) == 0:
            return np.zeros(0, np.int64)
        k = min(_CANDIDATES, len(self.centroids))
        _, cand = self._tree.query(points, k=k)
        cand = cand.reshape(len(points), k)
        tri = self.triangles[cand.ravel()]
        closest = trimesh.triangles.closest_point(tri, np.repeat(points, k, axis=0))
        d2 = np.sum((closest - np.repeat(points, k, axis=0)) ** 2, axis=1).reshape(len(points), k)
        return self.face_ids[cand[np.arange(len(points)), np.argmin(d2, axis=1)]]


def scalp_frames(head: HeadModel, vertices: np.ndarray | None = None) -> ScalpFrames:
    """TBN frames of every scalp face of ``head`` posed at (V, 3) ``vertices`` (default: template).

    Raises:
        ValueError: vertices of the wrong shape, or a scalp face without finite UV.
    """
    verts = head.v_template if vertices is None else np.asarray(vertices, dtype=np.float64)
    if verts.shape != head.v_template.shape:
        raise ValueError(f"prior/alignment.py: vertices {verts.shape}, expected {head.v_template.shape}")
    faces = head.f[head.scalp_faces]
    uv = head.scalp_uv[faces]  # (Fs, 3, 2)
    if not np.all(np.isfinite(uv)):
        raise ValueError("prior/alignment.py: head.scalp_uv has NaN on a scalp face")
    tri = verts[faces]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    n = np.cross(e1, e2)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    du1, dv1 = uv[:, 1, 0] - uv[:, 0, 0], uv[:, 1, 1] - uv[:, 0, 1]
    du2, dv2 = uv[:, 2, 0] - uv[:, 0, 0], uv[:, 2, 1] - uv[:, 0, 1]
    det = du1 * dv2 - du2 * dv1
    safe = np.where(np.abs(det) > 1e-18, det, 1.0)
    dpdu = (e1 * dv2[:, None] - e2 * dv1[:, None]) / safe[:, None]  # P(u + 1, v) - P(u, v) on the face plane
    t = dpdu - np.sum(dpdu * n, axis=1, keepdims=True) * n
    norm = np.linalg.norm(t, axis=1, keepdims=True)
    bad = (np.abs(det) <= 1e-18) | (norm[:, 0] < 1e-12)
    if bad.any():  # degenerate UV triangle: any tangent of the plane (x axis projected)
        alt = np.array([1.0, 0.0, 0.0]) - n[bad] * n[bad, :1]
        t[bad] = alt
        norm[bad] = np.linalg.norm(alt, axis=1, keepdims=True)
    t /= np.maximum(norm, 1e-300)
    b = np.cross(n, t)
    return ScalpFrames(face_ids=head.scalp_faces.copy(), triangles=tri, centroids=tri.mean(axis=1),
                       tangents=t, bitangents=b, normals=n)


def _check_strands(strands: np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(strands)
    if arr.ndim != 3 or arr.shape[-1] != 3 or arr.shape[1] < 1:
        raise ValueError(f"prior/alignment.py: {name} must be (N, L, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"prior/alignment.py: {name} has non-finite coordinates")
    return arr.astype(np.float64)


def align_strands(strands: np.ndarray, frames: ScalpFrames) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Express world strands in the TBN frame of the scalp face closest to each root.

    Args:
        strands: (N, L, 3) world points, metres, root first.
        frames: :func:`scalp_frames` of the head the strands grow on.
    Returns:
        local (N, L, 3) float64 with local[:, 0] == 0 (metres, axes t, b, n);
        face_idx (N,) int64 indices into ``head.f``; roots (N, 3) float64 world roots.
    """
    arr = _check_strands(strands, "strands")
    roots = arr[:, 0].copy()
    face_idx = frames.closest_faces(roots)
    rot = frames.rotations[frames.rows(face_idx)]  # (N, 3, 3)
    local = np.einsum("nij,nlj->nli", rot, arr - roots[:, None, :])
    local[:, 0] = 0.0
    return local, face_idx, roots


def unalign_strands(local: np.ndarray, frames: ScalpFrames, roots: np.ndarray,
                    face_idx: np.ndarray | None = None) -> np.ndarray:
    """Inverse of :func:`align_strands`: world (N, L, 3) = roots + R_f^T local.

    Args:
        local: (N, L, 3) strands in TBN coordinates, metres (root at the origin).
        frames: the frames used for alignment.
        roots: (N, 3) world root positions, metres.
        face_idx: (N,) faces (indices into ``head.f``); None looks up the closest scalp
            face to each root (the same choice :func:`align_strands` makes).
    """
    arr = _check_strands(local, "local")
    roots = np.asarray(roots, dtype=np.float64).reshape(-1, 3)
    if len(roots) != len(arr):
        raise ValueError(f"prior/alignment.py: {len(roots)} roots for {len(arr)} strands")
    if face_idx is None:
        face_idx = frames.closest_faces(roots)
    face_idx = np.asarray(face_idx, dtype=np.int64).reshape(-1)
    if len(face_idx) != len(arr):
        raise ValueError(f"prior/alignment.py: {len(face_idx)} face indices for {len(arr)} strands")
    rot = frames.rotations[frames.rows(face_idx)]
    return roots[:, None, :] + np.einsum("nji,nlj->nli", rot, arr)
