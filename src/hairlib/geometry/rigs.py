"""Camera rigs in numpy: look-at poses, pinhole intrinsics, orbit directions, and what an orbit of
cameras looks at (OpenCV convention, world units of the caller: metres for synthetic rigs).

A rig direction is given by an *azimuth* about world +y measured from +z (azimuth 0 looks back
along -z at a subject facing +z; 90 deg sits on +x) and an *elevation* above the horizontal plane
through the target. This is the FLAME frame of the synthetic subjects (+y up, +z the face's
direction, +x the subject's left).

Intrinsics: square pixels (fx == fy), principal point at the image centre ``((W - 1) / 2,
(H - 1) / 2)`` in the pixel-centres-at-integers convention of
:class:`hairlib.io.scene_types.Camera`; ``fov_deg`` is the *horizontal* field of view.

numpy only (no torch): synthesis, video registration and the ``hairlib`` command use it; torch
callers build a :class:`hairlib.geometry.cameras.CameraBatch` from the resulting cameras.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hairlib.io.scene_types import Camera


def look_at(center: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 1.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """World-to-camera pose of a camera at ``center`` looking at ``target``.

    OpenCV convention: camera z points from ``center`` to ``target``, camera y points *down*
    (opposite to the component of ``up`` orthogonal to z), x = y cross z points right.

    Args:
        center: (3,) camera centre, world.
        target: (3,) point looked at, world.
        up: (3,) world direction that appears upwards in the image.
    Returns:
        R: (3, 3) float64 world-to-camera rotation (det +1); t: (3,) float64 so that
        ``x_cam = R @ X + t`` and ``-R.T @ t == center``.
    Raises:
        ValueError: non-finite input, ``center == target`` or ``up`` parallel to the view axis.
    """
    c, g, u = (np.asarray(a, dtype=np.float64).reshape(-1) for a in (center, target, up))
    for name, a in (("center", c), ("target", g), ("up", u)):
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise ValueError(f"geometry/rigs.py look_at: {name} must be a finite (3,) vector, got {a}")
    z = g - c
    nz = np.linalg.norm(z)
    if nz < 1e-12:
        raise ValueError("geometry/rigs.py look_at: center and target coincide")
    z /= nz
    x = np.cross(z, u)
    nx = np.linalg.norm(x)
    if nx < 1e-9 * max(np.linalg.norm(u), 1e-300):
        raise ValueError(f"geometry/rigs.py look_at: up {u} is parallel to the viewing direction {z}")
    x /= nx
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=0)
    t = -R @ c
    return R, t


def intrinsics(width: int, height: int, fov_deg: float) -> np.ndarray:
    """(3, 3) K with horizontal field of view ``fov_deg``, square pixels, centred principal point."""
    f = 0.5 * width / math.tan(math.radians(fov_deg) / 2.0)
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def distance_for_sphere(radius: float, width: int, height: int, fov_deg: float = 30.0, fill: float = 0.9) -> float:
    """Camera distance at which a sphere of ``radius`` spans ``fill`` of the shorter image side.

    The sphere's silhouette from distance d is a disc of angular radius asin(r / d); we ask
    tan(asin(r / d)) = fill * tan(half field of view of the shorter axis). Same units as ``radius``.
    """
    if not (radius > 0 and math.isfinite(radius)) or not (0 < fill <= 1):
        raise ValueError(f"geometry/rigs.py distance_for_sphere: need radius > 0 and 0 < fill <= 1, got {radius}, {fill}")
    f = 0.5 * width / math.tan(math.radians(fov_deg) / 2.0)
    half_short = 0.5 * min(width, height) / f  # tan of the half fov along the shorter axis
    return radius / math.sin(math.atan(fill * half_short))


def orbit_direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """(3,) unit vector from the target to a camera at this azimuth (about +y from +z) and elevation."""
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    return np.array([math.cos(e) * math.sin(a), math.sin(e), math.cos(e) * math.cos(a)])


def look_at_rig(directions: Sequence[tuple[float, float]], target: np.ndarray, distance: float, K: np.ndarray,
                width: int, height: int, up: np.ndarray = (0.0, 1.0, 0.0)) -> list[Camera]:
    """Cameras at ``distance`` from ``target`` along each (azimuth, elevation) direction (degrees),
    all looking at it with ``up`` up; each gets a copy of the (3, 3) intrinsics ``K``."""
    g = np.asarray(target, dtype=np.float64).reshape(3)
    cams = []
    for az, el in directions:
        R, t = look_at(g + distance * orbit_direction(az, el), g, up)
        cams.append(Camera(K=np.array(K, dtype=np.float64), R=R, t=t, width=int(width), height=int(height)))
    return cams


def orbit_target(cameras: Sequence[Camera]) -> np.ndarray:
    """(3,) least-squares point closest to all optical axes: what the cameras look at (world)."""
    A = np.zeros((3, 3))
    b = np.zeros(3)
    for cam in cameras:
        d = np.asarray(cam.R)[2]
        P = np.eye(3) - np.outer(d, d)
        A += P
        b += P @ cam.center
    return np.linalg.lstsq(A, b, rcond=None)[0]


def camera_azimuths(cameras: Sequence[Camera]) -> np.ndarray:
    """(N,) azimuth in degrees of each camera centre about the orbit's up axis, in [-180, 180).

    Up axis: the normal of the plane through the camera centres when they lie near a plane
    (an orbit), sign-aligned with the cameras' mean up (-y of the OpenCV camera); else that mean
    up. Orbit centre: :func:`orbit_target`. Azimuth 0 is the direction of the first camera;
    positive azimuths turn counter-clockwise seen from the up axis.
    """
    C = np.stack([c.center for c in cameras])
    up_cam = -np.mean([np.asarray(c.R)[1] for c in cameras], axis=0)
    up_cam /= np.linalg.norm(up_cam) + 1e-300
    up = up_cam
    if len(C) >= 3:
        s, vt = np.linalg.svd(C - C.mean(0))[1:]
        if s[2] < 0.3 * s[1]:
            up = vt[2] * np.sign(vt[2] @ up_cam or 1.0)
    target = orbit_target(cameras)
    e1 = C[0] - target
    e1 -= (e1 @ up) * up
    e1 /= np.linalg.norm(e1) + 1e-300
    e2 = np.cross(up, e1)
    rel = C - target
    return np.degrees(np.arctan2(rel @ e2, rel @ e1))
