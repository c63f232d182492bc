"""Camera rigs around a synthetic subject (OpenCV convention, metres): the layouts of the
synthetic datasets. The general pieces (look-at poses, intrinsics, the camera distance for a
sphere, orbit directions) are in :mod:`hairlib.geometry.rigs`.

World frame of the synthetic subjects (FLAME): +y up, +z the direction the face looks,
+x the subject's left. A view's *azimuth* is measured about +y from +z (azimuth 0 looks at
the face, 90 deg looks at the subject's left side from +x); its *elevation* is the angle of
the camera centre above the horizontal plane through the target.

Intrinsics: square pixels (fx == fy), principal point at the image centre
``((W - 1) / 2, (H - 1) / 2)`` in the pixel-centres-at-integers convention of
:class:`hairlib.io.scene_types.Camera`; ``fov_deg`` is the *horizontal* field of view.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from hairlib.geometry.rigs import intrinsics, look_at_rig
from hairlib.io.scene_types import Camera

Layout = Literal["mixed", "ring", "elevated", "top"]
LAYOUTS: tuple[str, ...] = ("mixed", "ring", "elevated", "top")
MIN_SIZE, MAX_SIZE = 64, 4096

RING_ELEVATION_DEG = 5.0  # "head height": a little above the head centre, as a person stands
ELEVATED_ELEVATION_DEG = 40.0
TOP_ELEVATION_DEG = 78.0  # not 90: keeps +y a valid up vector and the face visible at the edge


def _directions(num_views: int, layout: str, rng: np.random.Generator) -> list[tuple[float, float]]:
    """(azimuth, elevation) pairs in degrees for the layout; azimuth 0 faces the subject."""

    def ring(n: int, elev: float, phase: float) -> list[tuple[float, float]]:
        if n <= 0:
            return []
        step = 360.0 / n
        az = phase + step * np.arange(n) + rng.uniform(-0.2, 0.2, n) * step
        el = elev + rng.uniform(-3.0, 3.0, n)
        return [(float(a % 360.0), float(e)) for a, e in zip(az, el)]

    if layout == "ring":
        return ring(num_views, RING_ELEVATION_DEG, 0.0)
    if layout == "elevated":
        return ring(num_views, ELEVATED_ELEVATION_DEG, 0.0)
    if layout == "top":
        # a cap: golden-angle azimuths, elevations from 55 deg up to the top elevation
        el = np.linspace(TOP_ELEVATION_DEG + 6.0, 55.0, num_views) if num_views > 1 else np.array([TOP_ELEVATION_DEG])
        az = (137.50776 * np.arange(num_views) + rng.uniform(0, 360.0)) % 360.0
        return [(float(a), float(min(e, 84.0))) for a, e in zip(az, el)]
    n_top = 0 if num_views < 4 else (1 if num_views < 12 else 2)
    n_elev = int(round(0.3 * (num_views - n_top))) if num_views >= 3 else 0
    n_ring = num_views - n_top - n_elev
    out = ring(n_ring, RING_ELEVATION_DEG, 0.0)
    out += ring(n_elev, ELEVATED_ELEVATION_DEG, 180.0 / max(n_elev, 1))  # staggered against the ring
    out += [(float((30.0 + 180.0 * k + rng.uniform(-20, 20)) % 360.0), TOP_ELEVATION_DEG) for k in range(n_top)]
    return out


def camera_rig(
    num_views: int,
    width: int,
    height: int,
    *,
    target: np.ndarray,
    distance: float,
    fov_deg: float = 30.0,
    layout: Layout = "mixed",
    seed: int = 0,
) -> list[Camera]:
    """Cameras on rings / a cap around ``target``, all looking at it with world +y up.

    Layouts: "ring" - all views on a ring at head height (elevation ~5 deg); "elevated" -
    a ring ~40 deg up; "top" - a cap between 55 and ~84 deg elevation; "mixed" - most views
    on the head-height ring, ~30% on the elevated ring (staggered in azimuth) and one (from
    4 views) or two (from 12 views) top views at ~78 deg. The first ring view faces the
    subject (azimuth ~0). Azimuths and elevations get a small seeded jitter (+-0.2 of the
    ring spacing, +-3 deg), so a rig is deterministic for a seed.

    Args:
        num_views: number of cameras, >= 1.
        width, height: image size in pixels, each in [64, 4096] (non-square allowed).
        target: (3,) world point every camera looks at (the head centre), metres.
        distance: camera-centre to target distance, metres (see :func:`hairlib.geometry.rigs.distance_for_sphere`).
        fov_deg: horizontal field of view in degrees, in (1, 170).
        layout: one of "mixed", "ring", "elevated", "top".
        seed: jitter seed.
    Returns:
        ``num_views`` :class:`Camera` objects in the OpenCV convention.
    """
    if isinstance(num_views, bool) or not isinstance(num_views, (int, np.integer)) or num_views < 1:
        raise ValueError(f"synth/cameras.py camera_rig: num_views must be an integer >= 1, got {num_views!r}")
    for name, s in (("width", width), ("height", height)):
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or not MIN_SIZE <= s <= MAX_SIZE:
            raise ValueError(f"synth/cameras.py camera_rig: {name} must be an integer in [{MIN_SIZE}, {MAX_SIZE}] px, got {s!r}")
    if not (isinstance(distance, (int, float, np.floating)) and math.isfinite(distance) and distance > 0):
        raise ValueError(f"synth/cameras.py camera_rig: distance must be a positive number of metres, got {distance!r}")
    if not (isinstance(fov_deg, (int, float, np.floating)) and 1.0 < fov_deg < 170.0):
        raise ValueError(f"synth/cameras.py camera_rig: fov_deg must be in (1, 170), got {fov_deg!r}")
    if layout not in LAYOUTS:
        raise ValueError(f"synth/cameras.py camera_rig: layout must be one of {LAYOUTS}, got {layout!r}")
    g = np.asarray(target, dtype=np.float64).reshape(-1)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise ValueError(f"synth/cameras.py camera_rig: target must be a finite (3,) point, got {target!r}")

    rng = np.random.default_rng(seed)
    K = intrinsics(int(width), int(height), float(fov_deg))
    return look_at_rig(_directions(int(num_views), layout, rng), g, float(distance), K, int(width), int(height))
