"""Synthetic training data for the hair / bust segmentation net (``hairlib.preprocess.segnet``).

Each *subject* is the template bust with random shape coefficients and a procedural
hairstyle (random style, length, parting, clumping, noise), rendered by
:func:`hairlib.synth.render.render_views` from a few random cameras (random layout, distance
1.0-2.4x the framing distance, field of view, a jittered look-at target) with a random hair
colour: one of the named presets of ``HAIR_COLORS`` or random (eumelanin, pheomelanin).
The renderer's background is a constant grey; we store the RGB render and the hair / bust
coverage masks (uint8, 255 = full pixel), and at training time
:func:`composite_background` replaces the grey by a random background (plain colour,
linear gradient, smoothed noise texture, or a crop of a ``skimage.data`` image; the
astronaut photo is excluded, it is the real-photo check) using the coverage as alpha.
The renderer's lights are fixed, so "lighting" variety comes from the image-space
augmentation in :func:`augment` (brightness, contrast, gamma, per-channel gain), plus a
random re-tint of the bust (skin tones and clothes-like colours).

Cache: ``<cache_dir>/subject_SSSS.npz`` with keys ``rgb`` (V, S, S, 3) uint8, ``hair``,
``bust`` (V, S, S) uint8 coverage and ``meta`` (JSON string); an existing file is reused, so
an interrupted generation resumes where it stopped.
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

log = logging.getLogger("hairlib.masks")

STYLES = ("straight", "wavy", "curly")
LENGTHS = ("short", "medium", "long")
PARTINGS = ("none", "center", "left", "right")
LABEL_BACKGROUND, LABEL_BUST, LABEL_HAIR = 0, 1, 2
_SK_IMAGES = ("coffee", "chelsea", "rocket", "camera", "coins", "brick", "grass", "gravel",
              "hubble_deep_field", "immunohistochemistry", "moon", "page", "text", "retina", "colorwheel", "cell")


@dataclass
class SegDataConfig:
    """How many synthetic subjects to render and how.

    Attributes:
        num_subjects: subjects (hairstyle + shape + colour) to render.
        views_per_subject: random cameras per subject.
        size: rendered image width = height, pixels (>= 64, the rig's minimum).
        num_strands: strands per hairstyle (1k-3k keeps a 128 px view at ~0.5 s).
        num_points: points per strand.
        spp: samples per pixel of the RGB pass; mask_spp: of the label pass.
        seed: base seed; subject s uses seed * 1000 + s.
    """

    num_subjects: int = 24
    views_per_subject: int = 6
    size: int = 128
    num_strands: int = 2000
    num_points: int = 32
    spp: int = 8
    mask_spp: int = 4
    seed: int = 0

    def validate(self) -> None:
        """Raise ValueError naming the key when a value is out of range."""
        for key, lo in (("num_subjects", 1), ("views_per_subject", 1), ("size", 64), ("num_strands", 1),
                        ("num_points", 2), ("spp", 1), ("mask_spp", 1)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ValueError(f"preprocess/seg_data.py SegDataConfig: key '{key}' must be an integer >= {lo}, got {v!r}")


def random_hair_color(rng: np.random.Generator) -> str | tuple[float, float]:
    """A preset name of HAIR_COLORS (half the time) or random (eumelanin, pheomelanin).

    Random colours: eumelanin log-uniform in [0.05, 8], pheomelanin uniform in [0, 2.5]
    (covers platinum blonde to black and strawberry blonde to red).
    """
    from hairlib.synth.render import HAIR_COLORS

    if rng.random() < 0.5:
        names = sorted(HAIR_COLORS)
        return names[int(rng.integers(len(names)))]
    return (float(math.exp(rng.uniform(math.log(0.05), math.log(8.0)))), float(rng.uniform(0.0, 2.5)))


def _random_cameras(rng: np.random.Generator, size: int, center: np.ndarray, radius: float, n: int) -> list:
    from hairlib.synth.cameras import LAYOUTS, camera_rig, distance_for_sphere

    fov = float(rng.uniform(20.0, 45.0))
    dist = distance_for_sphere(radius, size, size, fov, fill=0.9) * float(rng.uniform(1.0, 2.4))
    target = center + rng.normal(0.0, 0.25 * radius, 3) * np.array([1.0, 1.0, 0.3])
    target[1] -= float(rng.uniform(0.0, 0.8)) * radius  # frame more of the shoulders sometimes
    layout = LAYOUTS[int(rng.integers(len(LAYOUTS)))]
    cams = camera_rig(max(n, 2), size, size, target=target, distance=dist, fov_deg=fov, layout=layout,
                      seed=int(rng.integers(1 << 30)))
    idx = rng.permutation(len(cams))[:n]
    return [cams[i] for i in idx]


def render_subject_views(cfg: SegDataConfig, index: int, head=None) -> dict[str, np.ndarray | str]:
    """Render one random subject: ``rgb`` (V, S, S, 3) uint8, ``hair``/``bust`` (V, S, S) uint8, ``meta``."""
    from hairlib.head.template import template_head
    from hairlib.synth.hairstyle import HairstyleParams, generate_hairstyle
    from hairlib.synth.render import render_views

    rng = np.random.default_rng([int(cfg.seed), int(index)])
    head = head if head is not None else template_head()
    betas = rng.normal(0.0, 1.0, head.shapedirs.shape[2])
    verts = head.shaped_vertices(betas)
    params = HairstyleParams(style=STYLES[int(rng.integers(3))], length=LENGTHS[int(rng.integers(3))],
                             num_strands=int(cfg.num_strands), num_points=int(cfg.num_points),
                             parting=PARTINGS[int(rng.integers(4))], clumping=float(rng.uniform(0.0, 0.7)),
                             noise=float(rng.uniform(0.0, 0.6)), seed=int(rng.integers(1 << 30)))
    strands = generate_hairstyle(head, params, vertices=verts)
    color = random_hair_color(rng)
    center = np.asarray(head.meta["head_center"], dtype=np.float64).reshape(3)
    cams = _random_cameras(rng, cfg.size, center, float(head.meta["head_radius"]), cfg.views_per_subject)
    views = render_views(verts, head.f, strands, cams, spp=cfg.spp, mask_spp=cfg.mask_spp, hair_color=color,
                         seed=int(rng.integers(1 << 12)))  # render seed * 100003 + i must fit 32 bits
    u8 = lambda a: np.round(np.clip(a, 0, 1) * 255).astype(np.uint8)  # noqa: E731
    meta = {"style": params.style, "length": params.length, "parting": params.parting, "hair_color": color,
            "num_strands": cfg.num_strands, "size": cfg.size, "seed": cfg.seed}
    return {"rgb": np.stack([v.rgb for v in views]), "hair": np.stack([u8(v.hair_mask) for v in views]),
            "bust": np.stack([u8(v.bust_mask) for v in views]), "meta": json.dumps(meta)}


def generate_seg_dataset(cache_dir: str | Path, cfg: SegDataConfig) -> list[Path]:
    """Render (or reuse) ``cfg.num_subjects`` subject files in ``cache_dir``; returns their paths.

    A cached file is reused only when its stored size, seed, strand and view counts match ``cfg``.
    """
    from hairlib.head.template import template_head

    cfg.validate()
    root = Path(cache_dir)
    root.mkdir(parents=True, exist_ok=True)
    head, paths, t0 = None, [], time.perf_counter()
    for s in range(cfg.num_subjects):
        p = root / f"subject_{s:04d}.npz"
        if p.is_file():
            try:
                with np.load(p) as z:
                    m = json.loads(str(z["meta"]))
                    ok = (m.get("size") == cfg.size and m.get("seed", 0) == cfg.seed
                          and m.get("num_strands") == cfg.num_strands and len(z["rgb"]) == cfg.views_per_subject)
            except Exception:  # noqa: BLE001 - a truncated cache file is re-rendered
                ok = False
            if ok:
                paths.append(p)
                continue
        head = head if head is not None else template_head()
        data = render_subject_views(cfg, s, head)
        tmp = p.with_name(p.stem + ".tmp.npz")
        np.savez_compressed(tmp, **data)
        tmp.replace(p)
        paths.append(p)
        log.info("seg data: subject %d/%d rendered (%.0f s so far)", s + 1, cfg.num_subjects, time.perf_counter() - t0)
    return paths


def load_seg_arrays(paths: list[Path]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Concatenate cached subjects: rgb (N, S, S, 3) uint8, hair (N, S, S) uint8, bust (N, S, S) uint8."""
    rgb, hair, bust = [], [], []
    for p in paths:
        try:
            with np.load(p) as z:
                rgb.append(z["rgb"])
                hair.append(z["hair"])
                bust.append(z["bust"])
        except Exception as e:  # noqa: BLE001
            raise ValueError(f"{p}: unreadable segmentation cache file ({e}); delete it to re-render") from e
    return np.concatenate(rgb), np.concatenate(hair), np.concatenate(bust)


def labels_from_coverage(hair: np.ndarray, bust: np.ndarray) -> np.ndarray:
    """Class map (0 background, 1 bust, 2 hair) from uint8 coverages: hair if hair >= 50%,
    else bust if hair + bust >= 50%, else background."""
    h = hair.astype(np.int32)
    c = h + bust.astype(np.int32)
    out = np.where(c >= 128, LABEL_BUST, LABEL_BACKGROUND)
    return np.where(h >= 128, LABEL_HAIR, out).astype(np.uint8)


_SK_CACHE: dict[str, np.ndarray] = {}


def _skimage_crop(rng: np.random.Generator, size: int) -> np.ndarray:
    import skimage.data

    name = _SK_IMAGES[int(rng.integers(len(_SK_IMAGES)))]
    if name not in _SK_CACHE:
        a = np.asarray(getattr(skimage.data, name)())
        if a.dtype == bool:
            a = a.astype(np.uint8) * 255
        if a.ndim == 2:
            a = np.repeat(a[:, :, None], 3, axis=2)
        _SK_CACHE[name] = np.ascontiguousarray(a[:, :, :3].astype(np.uint8))
    img = _SK_CACHE[name]
    h, w = img.shape[:2]
    c = int(rng.integers(max(16, min(h, w) // 4), min(h, w) + 1))
    y, x = int(rng.integers(h - c + 1)), int(rng.integers(w - c + 1))
    crop = cv2.resize(img[y:y + c, x:x + c], (size, size), interpolation=cv2.INTER_AREA)
    return crop if rng.random() < 0.5 else crop[:, ::-1]


def random_background(rng: np.random.Generator, size: int) -> np.ndarray:
    """(size, size, 3) uint8: plain colour, gradient, smoothed noise, or a skimage.data crop."""
    kind = int(rng.integers(4))
    if kind == 0:
        return np.broadcast_to(rng.integers(0, 256, 3).astype(np.uint8), (size, size, 3)).copy()
    if kind == 1:
        a, b = rng.uniform(0, 255, 3), rng.uniform(0, 255, 3)
        ang = rng.uniform(0, 2 * math.pi)
        yy, xx = np.mgrid[0:size, 0:size] / max(size - 1, 1)
        t = np.clip(0.5 + (xx - 0.5) * math.cos(ang) + (yy - 0.5) * math.sin(ang), 0, 1)[..., None]
        return (a * (1 - t) + b * t).astype(np.uint8)
    if kind == 2:
        sigma = float(rng.uniform(1.0, size / 8))
        n = cv2.GaussianBlur(rng.random((size, size, 3)).astype(np.float32), (0, 0), sigma)
        n = (n - n.min()) / max(float(n.max() - n.min()), 1e-6)
        lo, hi = np.sort(rng.uniform(0, 255, (2, 3)), axis=0)
        return (lo + n * (hi - lo)).astype(np.uint8)
    return _skimage_crop(rng, size)


def composite_background(rgb: np.ndarray, hair: np.ndarray, bust: np.ndarray, background: np.ndarray) -> np.ndarray:
    """Replace the renderer's grey background: out = rgb + (1 - a) (bg - grey), a = hair + bust coverage."""
    from hairlib.synth.render import BACKGROUND_RADIANCE, srgb_encode

    grey = float(srgb_encode(np.array([BACKGROUND_RADIANCE]))[0])
    a = np.clip((hair.astype(np.float32) + bust.astype(np.float32)) / 255.0, 0, 1)[..., None]
    out = rgb.astype(np.float32) + (1.0 - a) * (background.astype(np.float32) - grey)
    return np.clip(out, 0, 255).astype(np.uint8)


def augment(rgb: np.ndarray, label: np.ndarray, rng: np.random.Generator, out_size: int) -> tuple[np.ndarray, np.ndarray]:
    """Training augmentation of one composited view, returning (out_size, out_size) arrays.

    Scale / crop (zoom 0.7-1.4 with a random shift, background-filled by reflection),
    horizontal flip, bust re-tint (p 0.5), brightness / contrast / gamma / per-channel gain
    jitter, Gaussian blur (p 0.3) and Gaussian noise (p 0.5).
    """
    s = rgb.shape[0]
    zoom = float(rng.uniform(0.7, 1.4))
    shift = rng.uniform(-0.15, 0.15, 2) * s
    M = np.array([[zoom, 0, (1 - zoom) * s / 2 + shift[0]], [0, zoom, (1 - zoom) * s / 2 + shift[1]]], np.float32)
    M *= out_size / s
    img = cv2.warpAffine(rgb, M, (out_size, out_size), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    lab = cv2.warpAffine(label, M, (out_size, out_size), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_REFLECT)
    if rng.random() < 0.5:
        img, lab = img[:, ::-1], lab[:, ::-1]
    x = img.astype(np.float32) / 255.0
    if rng.random() < 0.5:  # skin tone / clothes: re-tint the bust pixels
        tint = rng.uniform(0.2, 1.6, 3).astype(np.float32)
        x = np.where((lab == LABEL_BUST)[..., None], np.clip(x * tint, 0, 1), x)
    x = np.clip(x * rng.uniform(0.6, 1.4, 3).astype(np.float32) * rng.uniform(0.6, 1.5), 0, 1)
    m = x.mean()
    x = np.clip((x - m) * rng.uniform(0.7, 1.3) + m, 0, 1) ** rng.uniform(0.7, 1.4)
    if rng.random() < 0.3:
        x = cv2.GaussianBlur(x, (0, 0), float(rng.uniform(0.3, 1.2)))
    if rng.random() < 0.5:
        x = x + rng.normal(0, rng.uniform(0.005, 0.04), x.shape).astype(np.float32)
    return np.clip(x * 255.0, 0, 255).astype(np.uint8), np.ascontiguousarray(lab)
