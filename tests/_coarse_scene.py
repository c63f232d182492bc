"""A tiny analytic Stage I subject for tests: a head sphere (bust) under a larger hair sphere,
ray-cast exactly into a ring of cameras, written in the on-disk layout Stage I reads
(scene/, masks/{hair,bust,person}/, orientation/NNN.npz, head/head.obj + transform.json).
Hair strands run along world -y (down), so the true image orientation is the projection of -y."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

HEAD_C, HEAD_R = np.array([0.0, 0.0, 0.0]), 0.08
HAIR_C, HAIR_R = np.array([0.0, -0.025, -0.03]), 0.085  # behind and above the head (y down is +y)


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, -1.0, 0.0)):
    """OpenCV world-to-camera R, t looking from eye to target (image y along ``up`` reversed)."""
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, -np.asarray(up))
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return R, -R @ eye


def ring_cameras(n: int, size: int, dist: float = 0.45, elev: float = 0.15):
    from hairlib.io.scene_types import Camera

    f = size * 1.4
    K = np.array([[f, 0, (size - 1) / 2], [0, f, (size - 1) / 2], [0, 0, 1.0]])
    cams = []
    for i in range(n):
        a = 2 * math.pi * i / n
        eye = np.array([dist * math.sin(a), -elev, dist * math.cos(a)])
        R, t = look_at(eye, np.zeros(3))
        cams.append(Camera(K.copy(), R, t, size, size))
    return cams


def _sphere_hit(o, d, c, r):
    oc = o - c
    b = (oc * d).sum(-1)
    disc = b * b - ((oc * oc).sum(-1) - r * r)
    t = -b - np.sqrt(np.clip(disc, 0, None))
    return np.where(disc > 0, t, np.inf)


def render(cam, size: int):
    """Exact labels, colour and orientation of one view: rgb (H, W, 3) uint8, hair, bust (H, W), angle (H, W)."""
    v, u = np.mgrid[0:size, 0:size].astype(np.float64)
    pix = np.stack([u, v, np.ones_like(u)], -1).reshape(-1, 3)
    d = pix @ np.linalg.inv(cam.K).T @ cam.R
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    o = np.broadcast_to(cam.center, d.shape)
    th, tb = _sphere_hit(o, d, HAIR_C, HAIR_R), _sphere_hit(o, d, HEAD_C, HEAD_R)
    hair = np.isfinite(th) & (th <= tb)
    bust = np.isfinite(tb) & (tb < th)
    t = np.where(hair, th, np.where(bust, tb, 0.0))
    x = o + d * t[:, None]
    n = np.where(hair[:, None], (x - HAIR_C) / HAIR_R, (x - HEAD_C) / HEAD_R)
    shade = np.clip(0.4 + 0.6 * (n @ np.array([0.3, -0.6, 0.74])), 0.1, 1.0)[:, None]
    rgb = np.where(hair[:, None], np.array([0.45, 0.3, 0.15]) * shade, np.where(bust[:, None],
                   np.array([0.9, 0.7, 0.6]) * shade, 0.0))
    # orientation: projection of the world direction +y at x
    uv0 = (x @ cam.R.T + cam.t) @ cam.K.T
    uv1 = ((x + np.array([0, 1e-3, 0])) @ cam.R.T + cam.t) @ cam.K.T
    dd = uv1[:, :2] / uv1[:, 2:] - uv0[:, :2] / np.where(np.abs(uv0[:, 2:]) < 1e-9, 1e-9, uv0[:, 2:])
    angle = np.mod(np.arctan2(dd[:, 0], dd[:, 1]), math.pi)
    sh = (size, size)
    return ((rgb * 255).round().astype(np.uint8).reshape(size, size, 3), hair.reshape(sh).astype(np.float32),
            bust.reshape(sh).astype(np.float32), np.where(hair, angle, 0).reshape(sh).astype(np.float32))


def write_subject(root: Path, n_views: int = 6, size: int = 40, cams=None) -> Path:
    """Write the analytic subject under ``root`` (see module docstring); returns root."""
    import trimesh

    from hairlib.io.images import write_mask
    from hairlib.io.meshes import write_mesh
    from hairlib.io.scene import write_scene
    from hairlib.preprocess.orientation import OrientationMap, save_orientation

    root = Path(root)
    cams = cams if cams is not None else ring_cameras(n_views, size)
    views = [render(c, size) for c in cams]
    S = np.eye(4)
    S[:3, :3] *= 0.2
    write_scene(root / "scene", images=[v[0] for v in views], cameras=cams, scale_mat=S)
    for i, (rgb, hair, bust, angle) in enumerate(views):
        name = f"{i:03d}"
        for kind, m in (("hair", hair), ("bust", bust), ("person", np.maximum(hair, bust))):
            (root / "masks" / kind).mkdir(parents=True, exist_ok=True)
            write_mask(root / "masks" / kind / f"{name}.png", m)
        save_orientation(root / "orientation" / f"{name}.npz",
                         OrientationMap(angle, np.where(hair > 0, 0.01, 2.0).astype(np.float32), hair * 100.0))
    head = trimesh.creation.icosphere(subdivisions=3, radius=HEAD_R)
    (root / "head").mkdir(parents=True, exist_ok=True)
    write_mesh(root / "head" / "head.obj", np.asarray(head.vertices) + HEAD_C, np.asarray(head.faces))
    (root / "head" / "transform.json").write_text(json.dumps({"scene_units": "m", "scene_to_metres": 1.0}))
    return root


def dirs(root: Path) -> tuple[Path, Path, Path, Path]:
    return root / "scene", root / "masks", root / "orientation", root / "head"
