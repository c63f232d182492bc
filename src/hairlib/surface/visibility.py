"""Which mesh vertices the cameras see, by embree ray casting (trimesh + embreex).

The official code hard-rasterises hair + head at 2160 px from every camera and calls a vertex
seen when a face holding it wins a pixel. We cast one ray per (vertex, camera) instead: from the
camera centre towards the vertex, through the joined hair + bust mesh; the vertex is seen when it
projects into the image, lies in front of the camera and the first hit is no nearer than the
vertex itself minus ``eps``. This is the visibility the rasteriser approximates, exact for each
vertex, independent of the image size and of face sizes (a rasteriser at 256 px misses faces
smaller than a pixel), and costs V x K rays (FINDINGS: 160k rays in 0.02 s with embree).

Also here: the extra top cameras (the official code's three for H3DS) and per-pixel first-hit
renders of a mesh (for mask IoU in ``hairlib.coarse.evaluate``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import trimesh

from hairlib.geometry.rigs import intrinsics, look_at
from hairlib.io.scene_types import Camera

#: rays cast per embree call (bounds the memory of one query)
RAY_CHUNK = 400_000


def _first_hit_distance(mesh: trimesh.Trimesh, origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance along each unit ray to its first hit and the hit face (inf / -1: no hit); (R,) each."""
    t = np.full(len(origins), np.inf)
    tri = np.full(len(origins), -1, np.int64)
    for s in range(0, len(origins), RAY_CHUNK):
        o, d = origins[s:s + RAY_CHUNK], dirs[s:s + RAY_CHUNK]
        loc, ray, face = mesh.ray.intersects_location(o, d, multiple_hits=False)
        if len(ray):
            t[s + ray] = np.einsum("nc,nc->n", loc - o[ray], d[ray])
            tri[s + ray] = face
    return t, tri


def seen_by_camera(points: np.ndarray, mesh: trimesh.Trimesh, camera: Camera, eps: float) -> np.ndarray:
    """(N,) bool: the points (on or near ``mesh``, world) that ``camera`` sees (module docstring).

    Args:
        points: (N, 3) world, scene units.
        mesh: the occluders (the joined hair + bust mesh).
        camera: OpenCV camera; points outside its image or behind it are not seen.
        eps: occlusion tolerance, scene units.
    """
    P = np.asarray(points, np.float64)
    uv, z = camera.project(P)
    inside = (z > 0) & (uv[:, 0] >= -0.5) & (uv[:, 0] <= camera.width - 0.5) & (uv[:, 1] >= -0.5) & \
             (uv[:, 1] <= camera.height - 0.5)
    seen = np.zeros(len(P), bool)
    idx = np.flatnonzero(inside)
    if len(idx) == 0:
        return seen
    c = camera.center
    d = P[idx] - c
    dist = np.linalg.norm(d, axis=1)
    ok = dist > 0
    idx, d, dist = idx[ok], d[ok], dist[ok]
    d /= dist[:, None]
    t, _ = _first_hit_distance(mesh, np.broadcast_to(c, d.shape).copy(), d)
    seen[idx] = t >= dist - eps  # no hit at all (inf) also means nothing occludes the point
    return seen


def view_counts(points: np.ndarray, mesh: trimesh.Trimesh, cameras: Sequence[Camera], eps: float) -> np.ndarray:
    """(N,) int64: in how many of ``cameras`` each point is seen (:func:`seen_by_camera`)."""
    counts = np.zeros(len(points), np.int64)
    for cam in cameras:
        counts += seen_by_camera(points, mesh, cam, eps)
    return counts


def top_cameras(center: np.ndarray, radius: float, up: np.ndarray, forward: np.ndarray,
                elevations_deg: Sequence[float], distance: float = 2.0, size: int = 512) -> list[Camera]:
    """Cameras above the head looking at the bounding-sphere centre (the official code's H3DS top views).

    Camera k sits at ``center + distance * radius * (cos e_k f + sin e_k u)``: u the head's up
    axis, f its facing direction made orthogonal to u, e_k the elevation (90 deg: straight above;
    above 90 it leans over the back of the head). Its field of view holds the whole sphere.

    Args:
        center: (3,) bounding-sphere centre, world. radius: its radius, scene units.
        up, forward: (3,) world directions of the head's up axis and face (any length).
        elevations_deg: one elevation per camera, in (0, 180).
        distance: camera distance in sphere radii (> 1).
        size: square image size, pixels.
    """
    u = np.asarray(up, np.float64).reshape(3)
    u = u / np.linalg.norm(u)
    f = np.asarray(forward, np.float64).reshape(3)
    f = f - (f @ u) * u
    if np.linalg.norm(f) < 1e-9:
        raise ValueError(f"surface/visibility.py top_cameras: forward {forward} is parallel to up {up}")
    f /= np.linalg.norm(f)
    if not distance > 1:
        raise ValueError(f"surface/visibility.py top_cameras: distance must be > 1 sphere radius, got {distance}")
    fov = math.degrees(2 * math.asin(1.0 / distance)) * 1.1  # the sphere plus a 10 % margin
    K = intrinsics(size, size, min(fov, 170.0))
    g = np.asarray(center, np.float64).reshape(3)
    cams = []
    for e in elevations_deg:
        er = math.radians(float(e))
        pos = g + distance * radius * (math.cos(er) * f + math.sin(er) * u)
        view = (g - pos) / np.linalg.norm(g - pos)
        # image 'up' is the face direction seen from above; the head's up where that is ill-posed
        img_up = f if abs(view @ f) < 0.99 else u
        R, t = look_at(pos, g, img_up)
        cams.append(Camera(K=K.copy(), R=R, t=t, width=size, height=size))
    return cams


def render_first_hit(mesh: trimesh.Trimesh, camera: Camera, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel first hit of ``mesh`` from ``camera`` (pixel centres every ``stride`` pixels).

    Returns:
        face: (H', W') int64 index of the face hit (-1: background); depth: (H', W') camera z of
        the hit, scene units (inf: background). H' = ceil(H / stride), W' likewise.
    """
    cols = np.arange(0, camera.width, stride, dtype=np.float64)
    rows = np.arange(0, camera.height, stride, dtype=np.float64)
    uu, vv = np.meshgrid(cols, rows)
    pix = np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)], 1)
    d_cam = pix @ np.linalg.inv(camera.K).T
    d = d_cam @ camera.R  # R^T d_cam, row-wise
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    d /= norm
    o = np.broadcast_to(camera.center, d.shape).copy()
    t, tri = _first_hit_distance(mesh, o, d)
    z = t * (d @ camera.R[2])  # camera z of the hit point
    return tri.reshape(uu.shape), np.where(tri >= 0, z, np.inf).reshape(uu.shape)
