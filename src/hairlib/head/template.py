"""The procedural template bust (head, neck, shoulders) in FLAME's layout.

FLAME cannot be shipped, so hairlib builds its own adult bust as a smooth union of
ellipsoids and capsules (cranium, face, jaw, chin, cheeks, nose, ears, neck, trapezius,
upper torso cut flat at the bottom), meshed by marching cubes on a grid symmetric about
x = 0 and Taubin-smoothed. Frame: metres, +y up, +z forward (face), +x the subject's
left; the cranium centre is near the origin, the eyes at y ~ 0.

Sizes: head ~15.5 cm wide (above the ears), ~20.5 cm front to back, ~23 cm chin to crown;
shoulders ~40 cm wide; the bust is cut at y = -0.34 m with a flat closed cap.
"""

from __future__ import annotations

import functools

import numpy as np
import trimesh
from skimage.measure import marching_cubes

from hairlib.head.model import FLAME_KINTREE, JOINT_NAMES, HeadModel

GRID_STEP = 0.0042  # marching-cubes voxel, metres (~25k vertices)
BOTTOM_Y = -0.34  # flat cut of the torso
CRANIUM_CENTER = np.array([0.0, 0.022, -0.012])
_PAD = 0.06  # primitives are evaluated in their box grown by this (> every blend radius)


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    """Cubic Hermite step from 0 at ``e0`` to 1 at ``e1`` (``e0 > e1`` gives a falling step)."""
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _smin(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum (smooth union of two distance fields) of blend radius k."""
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)


class _Grid:
    """Axes of a regular grid; primitives are evaluated in their bounding boxes only."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray, step: float) -> None:
        nx = int(np.ceil(hi[0] / step))  # x axis symmetric about 0 (cell centres at +-(k+1/2)h)
        self.axes = [
            ((np.arange(-nx, nx) + 0.5) * step).astype(np.float32),
            np.arange(lo[1], hi[1] + step, step, dtype=np.float32),
            np.arange(lo[2], hi[2] + step, step, dtype=np.float32),
        ]
        self.shape = tuple(len(a) for a in self.axes)
        self.step = step

    def _sub(self, lo: np.ndarray, hi: np.ndarray):
        sl = [slice(int(np.searchsorted(a, l - _PAD)), int(np.searchsorted(a, h + _PAD)))
              for a, l, h in zip(self.axes, lo, hi)]
        x = self.axes[0][sl[0]][:, None, None]
        y = self.axes[1][sl[1]][None, :, None]
        z = self.axes[2][sl[2]][None, None, :]
        return tuple(sl), x, y, z

    def ellipsoid(self, c, r) -> np.ndarray:
        """Approximate signed distance of an ellipsoid (centre c, radii r), metres."""
        c, r = np.asarray(c, np.float32), np.asarray(r, np.float32)
        out = np.ones(self.shape, np.float32)
        sl, x, y, z = self._sub(c - r, c + r)
        qx, qy, qz = (x - c[0]) / r[0], (y - c[1]) / r[1], (z - c[2]) / r[2]
        k0 = np.sqrt(qx * qx + qy * qy + qz * qz)
        k1 = np.sqrt((qx / r[0]) ** 2 + (qy / r[1]) ** 2 + (qz / r[2]) ** 2)
        out[sl] = k0 * (k0 - 1.0) / np.maximum(k1, 1e-9)
        return out

    def capsule(self, a, b, ra: float, rb: float | None = None) -> np.ndarray:
        """Signed distance of a (tapered) capsule from a (radius ra) to b (radius rb), metres."""
        a, b = np.asarray(a, np.float32), np.asarray(b, np.float32)
        rb = ra if rb is None else rb
        out = np.ones(self.shape, np.float32)
        rmax = max(ra, rb)
        sl, x, y, z = self._sub(np.minimum(a, b) - rmax, np.maximum(a, b) + rmax)
        ba = b - a
        px, py, pz = x - a[0], y - a[1], z - a[2]
        h = np.clip((px * ba[0] + py * ba[1] + pz * ba[2]) / float(ba @ ba), 0.0, 1.0)
        d = np.sqrt((px - h * ba[0]) ** 2 + (py - h * ba[1]) ** 2 + (pz - h * ba[2]) ** 2)
        out[sl] = d - (ra + (rb - ra) * h)
        return out


def bust_field(grid: _Grid) -> np.ndarray:
    """The bust's implicit function on ``grid`` (negative inside, ~metres near the surface)."""
    g = grid
    mirror = lambda p: [-p[0], p[1], p[2]]  # noqa: E731
    d = _smin(g.ellipsoid(CRANIUM_CENTER, [0.079, 0.093, 0.098]),
              g.ellipsoid([0, -0.042, 0.022], [0.064, 0.072, 0.068]), 0.03)
    d = _smin(d, g.ellipsoid([0, -0.097, 0.052], [0.026, 0.02, 0.026]), 0.02)  # chin
    ja, jb = [0.055, -0.035, -0.005], [0.02, -0.1, 0.05]  # jaw line
    d = _smin(d, _smin(g.capsule(ja, jb, 0.016), g.capsule(mirror(ja), mirror(jb), 0.016), 0.01), 0.02)
    ch, chr_ = [0.036, -0.035, 0.052], [0.024, 0.018, 0.024]  # cheeks
    d = _smin(d, _smin(g.ellipsoid(ch, chr_), g.ellipsoid(mirror(ch), chr_), 0.01), 0.025)
    d = _smin(d, g.capsule([0, -0.002, 0.086], [0, -0.036, 0.104], 0.005, 0.011), 0.016)  # nose
    ear, ear_r = [0.074, -0.01, -0.012], [0.012, 0.03, 0.018]
    d = _smin(d, _smin(g.ellipsoid(ear, ear_r), g.ellipsoid(mirror(ear), ear_r), 0.01), 0.008)
    d = _smin(d, g.capsule([0, -0.05, -0.025], [0, -0.21, -0.02], 0.056), 0.03)  # neck
    ta, tb = [0.0, -0.19, -0.03], [0.15, -0.245, -0.025]  # trapezius to shoulder tips
    body = _smin(g.capsule(ta, tb, 0.055, 0.05), g.capsule(ta, mirror(tb), 0.055, 0.05), 0.02)
    body = _smin(body, g.ellipsoid([0, -0.33, -0.015], [0.175, 0.12, 0.105]), 0.05)  # torso
    d = _smin(d, body, 0.04)
    cut = (BOTTOM_Y - g.axes[1])[None, :, None]  # keep y > BOTTOM_Y
    return -_smin(-d, -np.broadcast_to(cut, d.shape), 0.004)


def mesh_bust(step: float = GRID_STEP) -> tuple[np.ndarray, np.ndarray]:
    """Marching-cubes mesh of :func:`bust_field`: vertices (V, 3) float64, faces (F, 3) int64.

    Watertight, counter-clockwise seen from outside (positive signed volume).
    """
    grid = _Grid(np.array([-0.25, BOTTOM_Y - 0.02, -0.16]), np.array([0.25, 0.14, 0.16]), step)
    field = bust_field(grid)
    verts, faces, _, _ = marching_cubes(field, 0.0, spacing=(step,) * 3, method="lewiner")
    verts = verts.astype(np.float64) + np.array([a[0] for a in grid.axes], np.float64)
    mesh = trimesh.Trimesh(verts, faces, process=False)
    trimesh.smoothing.filter_taubin(mesh, lamb=0.5, nu=0.53, iterations=8)
    if mesh.volume < 0:
        mesh.invert()
    if not mesh.is_watertight:
        raise RuntimeError("hairlib.head.template: marching cubes produced a non-watertight bust")
    return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)


# ---------------------------------------------------------------- landmarks
def landmark_targets_xy() -> np.ndarray:
    """(68, 2) frontal (x, y) positions of the iBUG-68 landmarks on the template, metres.

    Index 0 and the first eye/brow are on the subject's right (x < 0), as in iBUG's image
    order (a frontal photo shows the subject's right on the image left).
    """
    th = np.linspace(-np.pi / 2, np.pi / 2, 17)
    jaw = np.stack([0.062 * np.sin(th), -0.018 - 0.097 * np.cos(th) ** 1.2], 1)  # 0-16
    brow_r = np.array([[-0.056, 0.016], [-0.047, 0.024], [-0.037, 0.027], [-0.026, 0.026], [-0.015, 0.022]])
    brow_l = brow_r[::-1] * [-1, 1]  # 22-26 inner to outer
    nose = np.array([[0, 0.0], [0, -0.013], [0, -0.026], [0, -0.038],  # 27-30 bridge to tip
                     [-0.015, -0.049], [-0.008, -0.051], [0, -0.052], [0.008, -0.051], [0.015, -0.049]])
    eye_r = np.array([[-0.045, 0.0], [-0.038, 0.005], [-0.026, 0.005], [-0.017, 0.0], [-0.026, -0.004], [-0.038, -0.004]])
    eye_l = eye_r[[3, 2, 1, 0, 5, 4]] * [-1, 1]  # 42 inner corner, 45 outer corner
    mouth_o = np.array([[-0.025, -0.075], [-0.016, -0.069], [-0.006, -0.066], [0, -0.067], [0.006, -0.066],
                        [0.016, -0.069], [0.025, -0.075], [0.016, -0.082], [0.007, -0.085], [0, -0.086],
                        [-0.007, -0.085], [-0.016, -0.082]])
    mouth_i = np.array([[-0.02, -0.075], [-0.008, -0.072], [0, -0.072], [0.008, -0.072], [0.02, -0.075],
                        [0.008, -0.077], [0, -0.077], [-0.008, -0.077]])
    return np.concatenate([jaw, brow_r, brow_l, nose, eye_r, eye_l, mouth_o, mouth_i]).astype(np.float64)


def embed_landmarks(verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cast rays along -z at :func:`landmark_targets_xy`; returns face idx (68,), barycentrics (68, 3)."""
    mesh = trimesh.Trimesh(verts, faces, process=False)
    xy = landmark_targets_xy()
    origins = np.concatenate([xy, np.full((len(xy), 1), 0.5)], 1)
    dirs = np.tile([0.0, 0.0, -1.0], (len(xy), 1))
    loc, ray, tri = mesh.ray.intersects_location(origins, dirs, multiple_hits=True)
    face_idx = np.full(len(xy), -1, np.int64)
    points = np.zeros((len(xy), 3))
    for i in range(len(xy)):  # first hit = largest z
        hits = np.flatnonzero(ray == i)
        if hits.size == 0:
            raise RuntimeError(f"hairlib.head.template: landmark {i} ray missed the bust")
        j = hits[np.argmax(loc[hits, 2])]
        face_idx[i], points[i] = tri[j], loc[j]
    bary = trimesh.triangles.points_to_barycentric(verts[faces[face_idx]], points)
    return face_idx, np.clip(bary, 0.0, 1.0) / np.clip(bary, 0.0, 1.0).sum(1, keepdims=True)


# -------------------------------------------------------------------- scalp
#: hairline height y (metres) against |azimuth| about +y from the face direction, degrees:
#: forehead ~6.5 cm above the eyes, ~1 cm above the ears, down to the nape at the back.
HAIRLINE_DEG = np.array([0.0, 35.0, 60.0, 80.0, 100.0, 120.0, 150.0, 180.0])
HAIRLINE_Y = np.array([0.066, 0.06, 0.046, 0.032, 0.03, 0.0, -0.045, -0.068])
UV_AXIS = np.array([0.0, 1.0, -0.3]) / np.linalg.norm([0.0, 1.0, -0.3])  # crown direction


def hairline_y(points: np.ndarray) -> np.ndarray:
    """(N,) hairline height at the azimuth of each (N, 3) point about the cranium's vertical axis."""
    rel = points - CRANIUM_CENTER
    az = np.degrees(np.abs(np.arctan2(rel[:, 0], rel[:, 2])))
    return np.interp(az, HAIRLINE_DEG, HAIRLINE_Y)


def scalp_region(verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scalp faces (Fs,) (largest connected set above the hairline) and (V, 2) UV (NaN off-scalp).

    UV is an azimuthal-equidistant projection about ``UV_AXIS`` through the cranium centre:
    radius = polar angle / max polar angle / 2, so the crown maps near (0.5, 0.5) and the
    whole scalp into the disc of radius 0.5; oriented so UV triangles are counter-clockwise.
    """
    above = verts[:, 1] > hairline_y(verts)
    cand = np.flatnonzero(above[faces].all(1))
    comps = trimesh.graph.connected_components(
        trimesh.graph.face_adjacency(faces[cand]), nodes=np.arange(len(cand)), min_len=1)
    scalp = np.sort(cand[max(comps, key=len)])
    rel = verts - CRANIUM_CENTER
    rel /= np.linalg.norm(rel, axis=1, keepdims=True)
    e1 = np.array([1.0, 0.0, 0.0])
    e2 = np.cross(UV_AXIS, e1)
    polar = np.arccos(np.clip(rel @ UV_AXIS, -1.0, 1.0))
    azim = np.arctan2(rel @ e2, rel @ e1)
    used = np.unique(faces[scalp])
    r = 0.5 * polar / (polar[used].max() * (1.0 + 1e-6))
    uv = np.full((len(verts), 2), np.nan)
    uv[used] = np.stack([0.5 + r[used] * np.cos(azim[used]), 0.5 + r[used] * np.sin(azim[used])], 1)
    if np.median(uv_signed_areas(uv, faces[scalp])) < 0:
        uv[used, 0] = 1.0 - uv[used, 0]
    return scalp, uv


def uv_signed_areas(uv: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) signed areas of triangles ``faces`` in UV space (positive = counter-clockwise)."""
    a, b, c = uv[faces[:, 0]], uv[faces[:, 1]], uv[faces[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


# ------------------------------------------------------------ shape space
SHAPE_NAMES = ("head_width", "head_depth", "head_height", "cranium_roundness", "jaw_width",
               "chin", "forehead", "neck_length", "shoulder_width", "nose")


def _gauss(v: np.ndarray, c, sigma: float) -> np.ndarray:
    return np.exp(-np.sum((v - np.asarray(c)) ** 2, 1) / (2.0 * sigma**2))


def shape_basis(verts: np.ndarray, normals: np.ndarray, num_shape: int) -> np.ndarray:
    """(V, 3, S) smooth displacement fields, metres per unit beta (a few mm each).

    The first ten are the named :data:`SHAPE_NAMES`; further ones are normal-direction
    Gaussian bumps (sigma 3.5 cm, 2 mm) centred at Fibonacci points of the head sphere.
    """
    x, y, z = verts.T
    head = _smoothstep(-0.13, -0.07, y)
    c = CRANIUM_CENTER
    radial = (verts - c) / np.linalg.norm(verts - c, axis=1, keepdims=True)
    zero = np.zeros_like(x)
    fields = [
        0.004 * np.stack([x / 0.077, zero, zero], 1) * head[:, None],
        0.004 * np.stack([zero, zero, (z - c[2]) / 0.1], 1) * head[:, None],
        0.004 * np.stack([zero, (y - c[1]) / 0.115, zero], 1) * head[:, None],
        0.003 * radial * (_smoothstep(-0.01, 0.05, y) * _smoothstep(0.115, 0.07, y))[:, None],
        0.003 * np.stack([x / 0.06, zero, zero], 1) * (np.exp(-((y + 0.075) / 0.025) ** 2) * _smoothstep(-0.03, 0.02, z))[:, None],
        0.003 * np.array([0.0, -0.3, 1.0]) * _gauss(verts, [0, -0.11, 0.06], 0.022)[:, None],
        0.003 * np.array([0.0, 0.0, 1.0]) * _gauss(verts, [0, 0.055, 0.085], 0.03)[:, None],
        -0.005 * np.stack([zero, 1.0 - _smoothstep(-0.2, -0.1, y), zero], 1),
        0.005 * np.stack([x / 0.2, zero, zero], 1) * (1.0 - _smoothstep(-0.21, -0.16, y))[:, None],
        0.003 * np.array([0.0, -0.2, 1.0]) * _gauss(verts, [0, -0.035, 0.11], 0.012)[:, None],
    ]
    extra = max(0, num_shape - len(fields))
    k = np.arange(extra) + 0.5
    cy = 1.0 - 2.0 * k / max(extra, 1)
    ang = np.pi * (3.0 - np.sqrt(5.0)) * k
    rr = np.sqrt(1.0 - cy**2)
    for cx, cyy, cz in zip(rr * np.cos(ang), cy, rr * np.sin(ang)):
        bump = _gauss(verts, c + 0.09 * np.array([cx, cyy, cz]), 0.035) * head
        fields.append(0.002 * normals * bump[:, None])
    return np.stack(fields[:num_shape], axis=2)


# ---------------------------------------------------------------- skinning
def _ring_rows(verts: np.ndarray, masks: list[np.ndarray]) -> np.ndarray:
    reg = np.zeros((len(masks), len(verts)))
    for j, m in enumerate(masks):
        if m.sum() < 3:
            raise RuntimeError(f"hairlib.head.template: joint {JOINT_NAMES[j]} ring has {m.sum()} vertices")
        reg[j, m] = 1.0 / m.sum()
    return reg


def skinning(verts: np.ndarray, lmk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """J_regressor (5, V) as uniform averages of vertex rings, and LBS weights (V, 5).

    Rings: root = neck section at y = -0.13, neck = section at y = -0.095 (within 6.5 cm of
    the neck axis), jaw = vertices within 1.5 cm of both temporo-mandibular points, eyes =
    vertices within 1.2 cm of each eye's landmark centre. Weights blend root -> neck (the
    head) over y in [-0.17, -0.08], the lower face goes to the jaw; eye weights are zero
    (the template has no eyeballs).
    """
    x, y, z = verts.T
    horiz = np.hypot(x, z + 0.022)
    tmj = np.array([[0.062, -0.03, 0.0], [-0.062, -0.03, 0.0]])
    near = lambda p, r: np.linalg.norm(verts - p, axis=1) < r  # noqa: E731
    masks = [
        (np.abs(y + 0.13) < 0.004) & (horiz < 0.075),
        (np.abs(y + 0.095) < 0.004) & (horiz < 0.065),
        near(verts[np.argmin(np.linalg.norm(verts - tmj[0], axis=1))], 0.015)
        | near(verts[np.argmin(np.linalg.norm(verts - tmj[1], axis=1))], 0.015),
        near(lmk[42:48].mean(0), 0.012),  # left eye = subject's left = +x
        near(lmk[36:42].mean(0), 0.012),
    ]
    reg = _ring_rows(verts, masks)
    t = _smoothstep(-0.17, -0.08, y)
    jaw = _smoothstep(-0.045, -0.075, y) * _smoothstep(-0.01, 0.03, z) * _smoothstep(-0.14, -0.115, y)
    w = np.zeros((len(verts), 5))
    w[:, 0] = 1.0 - t
    w[:, 1] = t * (1.0 - jaw)
    w[:, 2] = t * jaw
    return reg, w


# ------------------------------------------------------------------- build
def build_template_head(num_shape: int = 10) -> HeadModel:
    """Build the procedural bust in FLAME's layout (deterministic, ~1-2 s).

    Args:
        num_shape: S, number of shape blendshapes (>= 1).
    Returns:
        HeadModel with ``posedirs`` all zeros (no pose correctives) and ``meta`` holding
        head_center/head_radius (sphere around the head and a 5 cm hair volume),
        joint and shape names.
    """
    if num_shape < 1:
        raise ValueError(f"hairlib.head.template: num_shape must be >= 1, got {num_shape}")
    verts, faces = mesh_bust()
    mesh = trimesh.Trimesh(verts, faces, process=False)
    normals = np.asarray(mesh.vertex_normals, np.float64)
    lmk_faces, lmk_bary = embed_landmarks(verts, faces)
    lmk = np.einsum("lk,lkc->lc", lmk_bary, verts[faces[lmk_faces]])
    scalp, uv = scalp_region(verts, faces)
    reg, weights = skinning(verts, lmk)
    head_pts = verts[verts[:, 1] > -0.12]
    center = np.array([0.0, 0.5 * (head_pts[:, 1].max() + head_pts[:, 1].min()),
                       0.5 * (head_pts[:, 2].max() + head_pts[:, 2].min())])
    radius = float(np.linalg.norm(head_pts - center, axis=1).max()) + 0.05
    meta = {
        "head_center": center, "head_radius": radius, "joint_names": list(JOINT_NAMES),
        "shape_names": list(SHAPE_NAMES[:num_shape]), "units": "metres",
        "frame": "FLAME: +y up, +z face direction, +x subject's left",
        "posedirs": "zeros (template has no pose correctives)", "grid_step": GRID_STEP,
    }
    return HeadModel(
        v_template=verts, f=faces, shapedirs=shape_basis(verts, normals, num_shape),
        posedirs=np.zeros((len(verts), 3, 9 * (len(JOINT_NAMES) - 1))), J_regressor=reg,
        weights=weights, kintree_table=FLAME_KINTREE.copy(), lmk_faces_idx=lmk_faces,
        lmk_bary_coords=lmk_bary, scalp_faces=scalp, scalp_uv=uv, meta=meta,
    )


@functools.lru_cache(maxsize=4)
def template_head(num_shape: int = 10) -> HeadModel:
    """Cached :func:`build_template_head` (treat the result as read-only)."""
    return build_template_head(num_shape)
