"""A tiny Stage II subject for tests, built in seconds: the template bust, a few hundred procedural
strands on its scalp as ground truth, blank views from a ring of cameras (GT depth = +inf, so every
strand point counts as visible), the head fit folder of the template (identity fit), a random
untrained strand VAE of the test size, and optionally a random tiny diffusion prior."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import torch


TINY_VAE = {"enc_block": "basic", "enc_layers": [1, 1], "enc_widths": [16, 32], "dec_layers": 3, "dec_width": 32}
TINY_UNET = {"model_channels": 16, "channel_mult": (1, 2), "num_blocks": 1, "attn_resolutions": (16,), "dropout": 0.0}


def _look_at(eye: np.ndarray, target: np.ndarray):
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, np.array([0.0, 1.0, 0.0]))
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return R, -R @ eye


def write_tiny_subject(root: Path, num_strands: int = 300, n_views: int = 4, size: int = 32, seed: int = 0) -> Path:
    """Write scene/ (with gt/), head/ and masks/ under ``root``; returns root."""
    from hairlib.head.template import template_head
    from hairlib.io.images import write_mask
    from hairlib.io.meshes import write_mesh
    from hairlib.io.scene import write_scene
    from hairlib.io.scene_types import Camera
    from hairlib.io.strands import write_strands
    from hairlib.fine.decode import sample_scalp_roots
    from hairlib.io.strandset import StrandSet

    root = Path(root)
    head = template_head()
    v = head.v_template
    # GT: 6 cm strands from scalp roots, leaving along the normal and bending down (the template's +y is up)
    roots = sample_scalp_roots(head, v, num_strands, seed=seed)
    n = roots.rotations[:, 2].numpy().astype(np.float64)
    t = np.linspace(0, 1, 100)[None, :, None]
    down = np.array([0.0, -1.0, 0.0])
    dirs = n[:, None, :] * (1 - t) + down * t
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    pts = roots.points.numpy()[:, None, :] + np.cumsum(dirs * (0.06 / 99), axis=1) - dirs[:, :1] * (0.06 / 99)
    strands = StrandSet.from_array(pts.astype(np.float32))
    centre = v.mean(0)
    radius = float(np.linalg.norm(v - centre, axis=1).max())
    f = size * 1.2
    K = np.array([[f, 0, (size - 1) / 2], [0, f, (size - 1) / 2], [0, 0, 1.0]])
    cams = []
    for i in range(n_views):
        a = 2 * math.pi * i / n_views
        eye = centre + 3 * radius * np.array([math.sin(a), 0.0, math.cos(a)])
        R, t = _look_at(eye, centre)
        cams.append(Camera(K.copy(), R, t, size, size))
    S = np.eye(4)
    S[:3, :3] *= radius
    S[:3, 3] = centre
    imgs = [np.full((size, size, 3), 128, np.uint8) for _ in cams]
    hair = [np.zeros((size, size), np.float32) + (np.arange(size)[:, None] < size // 2) for _ in cams]
    write_scene(root / "scene", images=imgs, cameras=cams, scale_mat=S, hair_masks=hair,
                bust_masks=[1 - h for h in hair])
    gt = root / "scene" / "gt"
    (gt / "depth").mkdir(parents=True, exist_ok=True)
    write_strands(gt / "strands.hair", strands)
    write_mesh(gt / "bust.obj", v, head.f)
    for i in range(n_views):
        np.savez_compressed(gt / "depth" / f"{i:03d}.npz", depth=np.full((size, size), np.inf, np.float32))
    hd = root / "head"
    hd.mkdir(parents=True, exist_ok=True)
    write_mesh(hd / "head.obj", v, head.f)
    sv, sf, suv = head.scalp_mesh(v)
    write_mesh(hd / "scalp.obj", sv, sf, uv=suv)
    (hd / "fit.json").write_text(json.dumps({"model": head.name}))
    (hd / "transform.json").write_text(json.dumps({"scene_units": "m", "scene_to_metres": 1.0, "fit_scale": 1.0,
                                                   "applied": False}))
    for kind, ms in (("hair", hair), ("bust", [1 - h for h in hair])):
        (root / "masks" / kind).mkdir(parents=True, exist_ok=True)
        for i, m in enumerate(ms):
            write_mask(root / "masks" / kind / f"{i:03d}.png", m)
    return root


def tiny_vae(path: Path | None = None, seed: int = 0):
    """A random strand VAE of the test size (optionally saved as strand_vae.pt)."""
    from hairlib.prior.vae import StrandVAE

    torch.manual_seed(seed)
    vae = StrandVAE(TINY_VAE).eval()
    if path is not None:
        torch.save({"model": vae.state_dict(), "model_config": vae.config}, path)
    return vae


def tiny_diffusion(path: Path, seed: int = 0) -> Path:
    """A random diffusion prior of the test size saved in load_diffusion's format."""
    from hairlib.prior.train_diffusion import build_model

    torch.manual_seed(seed)
    cfg = {"unet": dict(TINY_UNET)}
    model = build_model(cfg, 0.5, 64, 1.0)
    torch.save({"model": model.state_dict(), "config": cfg, "sigma_data": 0.5, "in_channels": 64,
                "latent_scale": 1.0}, path)
    return path
