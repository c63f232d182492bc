"""Synthetic training data for the hair / bust segmentation net (``hairlib.preprocess.segnet``).

Each *subject* is the template bust with random shape coefficients and a procedural
hairstyle (random style, length, parting, clumping, noise), rendered by
:func:`hairlib.synth.render.render_views` from a few random cameras (random layout, distance
1.0-2.4x the framing distance, field of view, a jittered look-at target) with a random hair
colour: one of the named presets of ``HAIR_COLORS`` or random (eumelanin, pheomelanin).
The renderer's background is a constant grey and its bust a bare skin-coloured mannequin
seen from anywhere around the head, while a real photo is mostly a frontal head-and-shoulders
portrait in clothes, in front of a room or a studio backdrop. We store the RGB render and the
hair / bust coverage masks (uint8, 255 = full pixel) and close that gap at training time in
:func:`synthesize_view`, working on the render and its coverages so the labels stay exact:
portrait framing (the person box 0.45-1.05 of the image width, its top near the upper edge) or
the whole view; a random background (plain, gradient, mottled noise, a crop of a
``skimage.data`` photo, or a defocused crop; the astronaut photo is excluded, it is the
real-photo check) composited through the coverage; a clothed torso (dark, saturated, light or
striped garment with folds, badges and a collar band) from the shoulders to the bottom edge,
under the hair and labelled bust; skin-tone and hair re-tints with strand-like streaks; and
the image-space jitter of a camera (exposure, contrast, gamma, white balance, blur,
resampling, noise, JPEG). The renderer's lights are fixed, so lighting variety is only this
image-space jitter.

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
_SK_IMAGES = ("coffee", "chelsea", "rocket", "camera", "coins", "brick", "grass", "gravel", "hubble_deep_field",
              "immunohistochemistry", "moon", "page", "text", "retina", "colorwheel", "cell", "clock", "checkerboard",
              "logo", "horse", "stereo_motorcycle", "binary_blobs", "shepp_logan_phantom")  # never "astronaut"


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
    from hairlib.geometry.rigs import distance_for_sphere
    from hairlib.synth.cameras import LAYOUTS, camera_rig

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


def _skimage_image(name: str) -> np.ndarray:
    """A ``skimage.data`` image as (H, W, 3) uint8 RGB (grey, bool, float, RGBA and tuples handled)."""
    import skimage.data

    if name == "astronaut":
        raise ValueError("preprocess/seg_data.py: skimage.data.astronaut() is the held-out real-photo check; never train on it")
    if name not in _SK_CACHE:
        a = getattr(skimage.data, name)()
        a = np.asarray(a[0] if isinstance(a, tuple) else a)
        if a.dtype == bool:
            a = a.astype(np.uint8) * 255
        elif a.dtype.kind == "f":
            a = np.round(np.clip((a - a.min()) / max(float(a.max() - a.min()), 1e-9), 0, 1) * 255).astype(np.uint8)
        if a.ndim == 2:
            a = np.repeat(a[:, :, None], 3, axis=2)
        _SK_CACHE[name] = np.ascontiguousarray(a[:, :, :3].astype(np.uint8))
    return _SK_CACHE[name]


def _skimage_crop(rng: np.random.Generator, size: int) -> np.ndarray:
    img = _skimage_image(_SK_IMAGES[int(rng.integers(len(_SK_IMAGES)))])
    h, w = img.shape[:2]
    c = int(rng.integers(max(16, min(h, w) // 4), min(h, w) + 1))
    y, x = int(rng.integers(h - c + 1)), int(rng.integers(w - c + 1))
    crop = cv2.resize(img[y:y + c, x:x + c], (size, size), interpolation=cv2.INTER_AREA)
    return crop if rng.random() < 0.5 else crop[:, ::-1]


# background kinds: plain, gradient, smoothed noise (mottled studio backdrop), photo crop, blurred photo crop
_BG_KIND_P = np.array([0.1, 0.12, 0.2, 0.38, 0.2])


def random_background(rng: np.random.Generator, size: int) -> np.ndarray:
    """(size, size, 3) uint8: plain colour, gradient, smoothed noise, a skimage.data crop, or a
    defocused (Gaussian-blurred) crop as behind a portrait; never the astronaut photo."""
    kind = int(rng.choice(len(_BG_KIND_P), p=_BG_KIND_P))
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
    crop = _skimage_crop(rng, size)
    if kind == 4:
        crop = cv2.GaussianBlur(crop, (0, 0), float(rng.uniform(1.0, size / 24 + 1.0)))
    return crop


def composite_background(rgb: np.ndarray, hair: np.ndarray, bust: np.ndarray, background: np.ndarray) -> np.ndarray:
    """Replace the renderer's grey background: out = rgb + (1 - a) (bg - grey), a = hair + bust coverage."""
    from hairlib.synth.render import BACKGROUND_RADIANCE, srgb_encode

    grey = float(srgb_encode(np.array([BACKGROUND_RADIANCE]))[0])
    a = np.clip((hair.astype(np.float32) + bust.astype(np.float32)) / 255.0, 0, 1)[..., None]
    out = rgb.astype(np.float32) + (1.0 - a) * (background.astype(np.float32) - grey)
    return np.clip(out, 0, 255).astype(np.uint8)


@dataclass
class SynthConfig:
    """Probabilities and ranges of :func:`synthesize_view` (fractions of the output size unless said).

    Attributes:
        p_portrait: head-and-shoulders framing (person box width ``portrait_width`` of the
            image, its top at ``portrait_top``); otherwise the whole render zoomed 0.7-1.4.
        p_clothes: a clothed torso from the shoulders to the bottom edge (bust class), in
            portrait framing; ``p_clothes_whole`` in whole-view framing (the small, often
            rear-view mannequin rarely looks like a clothed portrait).
        p_skin, p_hair_tint, p_hair_streaks: re-tint of skin, hair; per-strand-like streaks.
        p_blur, p_resample, p_noise, p_jpeg: Gaussian blur, down-up resampling, sensor noise,
            JPEG re-encoding at quality ``jpeg_quality``.
        p_light: a smooth illumination field over the whole image (a directional fall-off
            times a vignette, gain 1 -+ ``light_strength``): the renderer's lights are fixed.
        p_shot_noise: within the noise step, signal-dependent (shot) noise plus per-channel
            (chroma) noise instead of plain Gaussian noise, as a small real sensor gives.
        p_motion_blur: a short linear motion blur (3-7 px at 128 px) in a random direction.
    """

    p_portrait: float = 0.6
    portrait_width: tuple[float, float] = (0.45, 1.05)
    portrait_top: tuple[float, float] = (0.0, 0.22)
    p_clothes: float = 0.75
    p_clothes_whole: float = 0.2
    p_skin: float = 0.7
    p_hair_tint: float = 0.5
    p_hair_streaks: float = 0.5
    p_blur: float = 0.3
    p_resample: float = 0.2
    p_noise: float = 0.5
    p_jpeg: float = 0.4
    jpeg_quality: tuple[int, int] = (25, 90)
    p_light: float = 0.4
    light_strength: float = 0.35
    p_shot_noise: float = 0.5
    p_motion_blur: float = 0.1


def _frame_matrix(cov: np.ndarray, rng: np.random.Generator, out_size: int, cfg: SynthConfig) -> tuple[np.ndarray, bool]:
    """2x3 affine map render pixels -> output pixels (isotropic zoom + shift), and whether portrait."""
    s = cov.shape[0]
    ys, xs = np.nonzero(cov >= 128)
    portrait = rng.random() < cfg.p_portrait and len(xs) >= 20
    if portrait:
        x0, x1 = np.percentile(xs, [1, 99])
        zoom = min(float(rng.uniform(*cfg.portrait_width)) * out_size / max(float(x1 - x0 + 1), 1.0), 4.0 * out_size / s)
        tx = out_size * (0.5 + float(rng.uniform(-0.12, 0.12))) - zoom * 0.5 * (x0 + x1)
        ty = float(rng.uniform(*cfg.portrait_top)) * out_size - zoom * float(ys.min())
    else:
        zoom = float(rng.uniform(0.7, 1.4)) * out_size / s
        shift = rng.uniform(-0.15, 0.15, 2) * out_size
        tx, ty = out_size / 2 - zoom * s / 2 + shift[0], out_size / 2 - zoom * s / 2 + shift[1]
    return np.array([[zoom, 0, tx], [0, zoom, ty]], np.float32), bool(portrait)


def _smooth_noise(rng: np.random.Generator, shape: tuple[int, int], sigma_x: float, sigma_y: float) -> np.ndarray:
    """Zero-mean, unit-range (about [-1, 1]) blurred noise of (H, W)."""
    n = cv2.GaussianBlur(rng.random(shape).astype(np.float32), (0, 0), sigmaX=max(sigma_x, 0.3), sigmaY=max(sigma_y, 0.3))
    n -= n.mean()
    return n / max(float(np.abs(n).max()), 1e-6)


def _cloth_texture(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, n, 3) float32 sRGB in [0, 1]: a garment colour (dark, saturated, light or a photo
    stripes) with fold shading, optional badges and a collar band (band drawn by the caller)."""
    kind = rng.choice(4, p=[0.3, 0.35, 0.15, 0.2])  # dark, saturated, light, two-colour stripes
    if kind == 0:  # black, navy, charcoal
        base = np.clip(rng.uniform(0.02, 0.2) + rng.normal(0, 0.03, 3), 0, 1)
    elif kind == 1:  # saturated colour
        hsv = np.uint8([[[rng.integers(0, 180), rng.integers(120, 256), rng.integers(90, 256)]]])
        base = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0] / 255.0
    elif kind == 2:  # white / grey / beige
        base = np.clip(rng.uniform(0.6, 0.95) + rng.normal(0, 0.04, 3), 0, 1)
    if kind == 3:  # stripes / checks of two garment colours (not a photo crop: that reads as background)
        a, b = rng.uniform(0, 1, (2, 3)).astype(np.float32)
        period, ang = float(rng.uniform(3, n / 6)), float(rng.uniform(0, math.pi))
        yy, xx = np.mgrid[0:n, 0:n].astype(np.float32)
        t = np.sin((xx * math.cos(ang) + yy * math.sin(ang)) * 2 * math.pi / period) > 0
        if rng.random() < 0.3:
            t ^= np.sin((-xx * math.sin(ang) + yy * math.cos(ang)) * 2 * math.pi / period) > 0
        tex = np.where(t[..., None], a, b).astype(np.float32)
    else:
        tex = np.broadcast_to(base.astype(np.float32), (n, n, 3)).copy()
    fold = _smooth_noise(rng, (n, n), n * rng.uniform(0.03, 0.15), n * rng.uniform(0.03, 0.15))
    tex *= (1.0 + float(rng.uniform(0.1, 0.4)) * fold)[..., None]
    for _ in range(int(rng.integers(0, 4))):  # badges, logos, pockets
        colour = rng.uniform(0, 1, 3).tolist()
        px, py = (int(v) for v in rng.integers(0, n, 2))
        r = int(rng.uniform(0.03, 0.12) * n) + 1
        if rng.random() < 0.5:
            cv2.circle(tex, (px, py), r, colour, -1)
        else:
            cv2.rectangle(tex, (px, py), (px + 2 * r, py + r), colour, -1)
    return np.clip(tex, 0, 1)


def _clothes(person: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Soft (H, W) float32 alpha of a torso below the person's shoulders down to the bottom edge.

    ``person``: (H, W) float coverage in [0, 1]. Top line at 40-80 % of the person's
    height (a high collar at the neck to a low shoulder line), half-width growing (sqrt profile
    = rounded shoulders) from 0.15-0.5 to 0.55-1.3 of the person's width, an optional neckline
    ellipse left open.
    """
    h, w = person.shape
    ys, xs = np.nonzero(person >= 0.5)
    if len(ys) < 20:
        return np.zeros((h, w), np.float32)
    top, bot = float(ys.min()), float(ys.max())
    ph = bot - top + 1
    x0, x1 = np.percentile(xs, [2, 98])
    pw, cx = float(x1 - x0 + 1), 0.5 * float(x0 + x1)
    y_t = top + float(rng.uniform(0.4, 0.8)) * ph
    w0, w1 = float(rng.uniform(0.15, 0.5)) * pw, float(rng.uniform(0.55, 1.3)) * pw
    hs = float(rng.uniform(0.1, 0.4)) * ph
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    hw = w0 + (w1 - w0) * np.sqrt(np.clip((yy - y_t) / hs, 0, 1))
    m = (yy >= y_t) & (np.abs(xx - cx) <= hw)
    if rng.random() < 0.6:
        rx, ry = float(rng.uniform(0.08, 0.25)) * pw, float(rng.uniform(0.05, 0.3)) * ph
        m &= ((xx - cx) / rx) ** 2 + ((yy - y_t) / ry) ** 2 > 1.0
    return cv2.GaussianBlur(m.astype(np.float32), (0, 0), 0.7)


def _light_field(rng: np.random.Generator, n: int, strength: float) -> np.ndarray:
    """(n, n) float32 gain about 1: a linear fall-off across a random direction times a radial
    vignette, peak-to-peak at most about ``2 * strength``."""
    yy, xx = (np.mgrid[0:n, 0:n].astype(np.float32) + 0.5) / n - 0.5
    ang = float(rng.uniform(0, 2 * math.pi))
    ramp = xx * math.cos(ang) + yy * math.sin(ang)  # in [-0.71, 0.71]
    g = 1.0 + float(rng.uniform(0.3, 1.0)) * strength * 1.4 * ramp
    g *= 1.0 - float(rng.uniform(0.0, 1.0)) * strength * (xx ** 2 + yy ** 2) * 2.0
    return g.astype(np.float32)


def _motion_kernel(rng: np.random.Generator, n: int) -> np.ndarray:
    """A normalised line kernel of length 3-7 px at n = 128 (scaled with n) at a random angle."""
    length = max(2, int(round(float(rng.uniform(3, 7)) * n / 128)))
    k = np.zeros((length | 1, length | 1), np.float32)
    c = (length | 1) // 2
    ang = float(rng.uniform(0, math.pi))
    dx, dy = math.cos(ang) * c, math.sin(ang) * c
    cv2.line(k, (int(round(c - dx)), int(round(c - dy))), (int(round(c + dx)), int(round(c + dy))), 1.0, 1)
    return k / max(float(k.sum()), 1e-6)


def synthesize_view(rgb: np.ndarray, hair: np.ndarray, bust: np.ndarray, rng: np.random.Generator, out_size: int,
                    cfg: SynthConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One training example from a cached render: (out_size, out_size, 3) uint8 RGB and class map.

    Args:
        rgb: (S, S, 3) uint8 render on the renderer's grey background.
        hair, bust: (S, S) uint8 coverages (255 = full pixel), from the render's label pass.
        rng: the sampling generator. out_size: output width = height, pixels.
        cfg: probabilities and ranges (:class:`SynthConfig`).
    Returns:
        image and (out_size, out_size) uint8 labels (0 background, 1 bust, 2 hair).

    Steps, all done on the render and its coverages so labels stay exact: framing (portrait or
    whole view) applied to RGB and coverages with an empty border (no mirrored copies);
    random background composited through the coverage; a clothed torso drawn over the bust but
    under the hair (hair coverage keeps the hair in front), labelled bust; skin re-tint (skin
    tones or arbitrary), hair re-tint (darker / warmer / ashier) and strand-aligned streaks;
    horizontal flip; illumination field; exposure, contrast, gamma, white balance; blur, motion
    blur, resampling, noise (Gaussian, or shot + chroma), JPEG.
    """
    from hairlib.synth.render import BACKGROUND_RADIANCE, srgb_encode

    cfg = cfg or SynthConfig()
    n = int(out_size)
    grey = float(srgb_encode(np.array([BACKGROUND_RADIANCE]))[0])
    cov = hair.astype(np.int32) + bust.astype(np.int32)
    M, portrait = _frame_matrix(cov, rng, n, cfg)
    warp = lambda a, v: cv2.warpAffine(a, M, (n, n), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,  # noqa: E731
                                       borderValue=v)
    img = warp(rgb, (grey, grey, grey))
    ah = warp(hair.astype(np.float32) / 255.0, 0.0)
    ab = warp(bust.astype(np.float32) / 255.0, 0.0)
    person = np.clip(ah + ab, 0, 1)
    img = composite_background(img, np.round(ah * 255).astype(np.uint8), np.round(ab * 255).astype(np.uint8),
                               random_background(rng, n)).astype(np.float32) / 255.0
    skin = ab * (1.0 - ah)
    if rng.random() < cfg.p_skin:  # skin tones (brightness + warmth) or arbitrary paint
        if rng.random() < 0.7:
            tint = float(rng.uniform(0.3, 1.3)) * np.array([1.0, rng.uniform(0.8, 1.02), rng.uniform(0.65, 1.02)])
        else:
            tint = rng.uniform(0.2, 1.6, 3)
        img *= 1.0 + skin[..., None] * (tint.astype(np.float32) - 1.0)
    cloth = np.zeros((n, n), np.float32)
    if rng.random() < (cfg.p_clothes if portrait else cfg.p_clothes_whole):
        cloth = _clothes(person, rng)
        tex = _cloth_texture(rng, n)
        if rng.random() < 0.4:  # collar band along the garment's upper edge
            k = int(rng.integers(2, max(3, n // 12)))
            m = cloth > 0.5
            above = np.zeros_like(m)
            above[k:] = m[:-k]
            tex[m & ~above] = rng.uniform(0, 1, 3).astype(np.float32)
        w = (cloth * (1.0 - ah))[..., None]
        img = img * (1.0 - w) + tex * w
    if rng.random() < cfg.p_hair_tint:
        g = float(rng.uniform(0.3, 1.8)) * np.array([1.0, rng.uniform(0.8, 1.1), rng.uniform(0.6, 1.15)])
        img *= 1.0 + ah[..., None] * (g.astype(np.float32) - 1.0)
    if rng.random() < cfg.p_hair_streaks:
        st = _smooth_noise(rng, (n, n), rng.uniform(0.3, 1.0), rng.uniform(2.0, 8.0))
        img *= (1.0 + float(rng.uniform(0.1, 0.5)) * st * ah)[..., None]
    lab = np.where(ah >= 0.5, LABEL_HAIR,
                   np.where((person >= 0.5) | (cloth >= 0.5), LABEL_BUST, LABEL_BACKGROUND)).astype(np.uint8)
    if rng.random() < 0.5:
        img, lab = img[:, ::-1], lab[:, ::-1]
    x = np.clip(img, 0, 1)
    if rng.random() < cfg.p_light:
        x = x * _light_field(rng, n, cfg.light_strength)[..., None]
    x = np.clip(x * rng.uniform(0.75, 1.25, 3).astype(np.float32) * rng.uniform(0.6, 1.5), 0, 1)
    m = x.mean()
    x = np.clip((x - m) * rng.uniform(0.7, 1.3) + m, 0, 1) ** rng.uniform(0.7, 1.4)
    x = np.ascontiguousarray(x, dtype=np.float32)
    if rng.random() < cfg.p_blur:
        x = cv2.GaussianBlur(x, (0, 0), float(rng.uniform(0.3, 1.2)))
    if rng.random() < cfg.p_motion_blur:
        x = cv2.filter2D(x, -1, _motion_kernel(rng, n), borderType=cv2.BORDER_REFLECT)
    if rng.random() < cfg.p_resample:
        f = float(rng.uniform(0.4, 0.8))
        small = cv2.resize(x, (max(8, round(n * f)),) * 2, interpolation=cv2.INTER_AREA)
        x = cv2.resize(small, (n, n), interpolation=cv2.INTER_LINEAR)
    if rng.random() < cfg.p_noise:
        if rng.random() < cfg.p_shot_noise:  # shot noise ~ sqrt(signal), plus chroma noise at 1/4 resolution
            shot = np.sqrt(np.clip(x, 0, 1) * float(rng.uniform(0.0002, 0.003)))
            q = max(2, n // 4)
            chroma = cv2.resize(rng.normal(0, rng.uniform(0.003, 0.02), (q, q, 3)).astype(np.float32), (n, n),
                                interpolation=cv2.INTER_LINEAR)
            x = x + shot * rng.standard_normal(x.shape).astype(np.float32) + chroma
        else:
            x = x + rng.normal(0, rng.uniform(0.005, 0.04), x.shape).astype(np.float32)
    out = np.clip(x * 255.0 + 0.5, 0, 255).astype(np.uint8)
    if rng.random() < cfg.p_jpeg:
        q = int(rng.integers(cfg.jpeg_quality[0], cfg.jpeg_quality[1] + 1))
        ok, buf = cv2.imencode(".jpg", cv2.cvtColor(out, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, q])
        out = cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB) if ok else out
    return np.ascontiguousarray(out), np.ascontiguousarray(lab)
