"""Augmentations of aligned strands (supplement, "USC-HairSalon"), numpy, seeded.

Strands are (N, L, 3) in their root's TBN frame (:mod:`hairlib.prior.alignment`): axes
(t, b, n), metres, root at the origin. Every augmentation keeps the root at the origin
and L points (re-sampled uniformly in arc length where the spacing changes):

* flip: mirror across the t-n plane (negate the bitangent coordinate); an involution;
* stretch / squeeze: scale by s along the strand's root-to-tip chord (perpendicular
  components kept, so a curl's pitch grows but not its radius), then re-sample;
* rotation about the normal by an angle in [-max, max];
* curliness: add a helix of radius r and period P around the strand, faded in from the root;
* cutting: keep the first fraction c of the arc length, re-sampled to L points.

:func:`augment_strands` draws each strand's parameters independently;
:func:`augment_hairstyle` draws one set for the whole hairstyle and never flips or rotates.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass
class AugmentConfig:
    """Probabilities and ranges of the augmentations (lengths in metres, angles in degrees)."""

    p_flip: float = 0.5
    p_stretch: float = 0.3
    stretch_range: tuple[float, float] = (0.8, 1.2)
    p_rotate: float = 0.5
    rotate_max_deg: float = 30.0
    p_curl: float = 0.2
    curl_radius: tuple[float, float] = (0.002, 0.008)
    curl_period: tuple[float, float] = (0.015, 0.05)
    curl_ramp: float = 0.015  # arc length over which the added helix fades in
    p_cut: float = 0.2
    cut_range: tuple[float, float] = (0.5, 1.0)

    def validate(self) -> None:
        """Raise ValueError naming the bad field."""
        where = "prior/augment.py: AugmentConfig"
        for k, v in asdict(self).items():
            if k.startswith("p_") and not 0.0 <= float(v) <= 1.0:
                raise ValueError(f"{where}.{k}: probability {v} not in [0, 1]")
            if isinstance(v, (tuple, list)) and (len(v) != 2 or not 0.0 < v[0] <= v[1]):
                raise ValueError(f"{where}.{k}: range {v} must be (lo, hi) with 0 < lo <= hi")
        if self.cut_range[1] > 1.0:
            raise ValueError(f"{where}.cut_range: {self.cut_range} must lie in (0, 1]")
        if self.rotate_max_deg < 0 or self.curl_ramp < 0:
            raise ValueError(f"{where}: rotate_max_deg and curl_ramp must be >= 0")


def _check(local: np.ndarray) -> np.ndarray:
    arr = np.asarray(local, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[-1] != 3 or arr.shape[1] < 2:
        raise ValueError(f"prior/augment.py: strands must be (N, L >= 2, 3), got {arr.shape}")
    return arr


def arc_length(local: np.ndarray) -> np.ndarray:
    """(N, L) cumulative arc length of (N, L, 3) polylines, 0 at the root."""
    seg = np.linalg.norm(np.diff(local, axis=1), axis=2)
    return np.concatenate([np.zeros((len(local), 1)), np.cumsum(seg, axis=1)], axis=1)


def resample_prefix(local: np.ndarray, fraction: np.ndarray | float = 1.0, num_points: int | None = None) -> np.ndarray:
    """Re-sample the first ``fraction`` (N,) of each strand's arc length to ``num_points`` (default L) points.

    Vectorised linear interpolation; zero-length strands stay at the origin.
    """
    arr = _check(local)
    n, l, _ = arr.shape
    m = l if num_points is None else int(num_points)
    s = arc_length(arr)
    total = s[:, -1]
    frac = np.broadcast_to(np.asarray(fraction, dtype=np.float64), (n,))
    target = np.linspace(0.0, 1.0, m)[None, :] * (frac * total)[:, None]
    # one global searchsorted: strand i's normalised arc length lives in [2i, 2i + 1]
    safe = np.where(total > 0, total, 1.0)[:, None]
    base = 2.0 * np.arange(n, dtype=np.float64)[:, None]
    idx = np.searchsorted((s / safe + base).ravel(), (target / safe + base).ravel(), side="right").reshape(n, m) - 1
    idx = np.clip(idx - (np.arange(n) * l)[:, None], 0, l - 2)
    s0, s1 = np.take_along_axis(s, idx, 1), np.take_along_axis(s, idx + 1, 1)
    w = np.clip((target - s0) / np.where(s1 > s0, s1 - s0, 1.0), 0.0, 1.0)[..., None]
    p0 = np.take_along_axis(arr, idx[..., None].repeat(3, 2), 1)
    p1 = np.take_along_axis(arr, (idx + 1)[..., None].repeat(3, 2), 1)
    out = p0 + w * (p1 - p0)
    out[:, 0] = arr[:, 0]
    return out


def flip(local: np.ndarray) -> np.ndarray:
    """Mirror across the t-n plane: negate the bitangent coordinate. flip(flip(x)) == x."""
    out = _check(local).copy()
    out[..., 1] = -out[..., 1]
    return out


def rotate_about_normal(local: np.ndarray, angle_rad: np.ndarray | float) -> np.ndarray:
    """Rotate each strand by ``angle_rad`` (N,) about the local normal (z) axis."""
    arr = _check(local)
    a = np.broadcast_to(np.asarray(angle_rad, dtype=np.float64), (len(arr),))
    c, s = np.cos(a)[:, None], np.sin(a)[:, None]
    out = arr.copy()
    out[..., 0] = c * arr[..., 0] - s * arr[..., 1]
    out[..., 1] = s * arr[..., 0] + c * arr[..., 1]
    return out


def stretch(local: np.ndarray, scale: np.ndarray | float) -> np.ndarray:
    """Scale by ``scale`` (N,) along each strand's root-to-tip chord, then re-sample in arc length."""
    arr = _check(local)
    s = np.broadcast_to(np.asarray(scale, dtype=np.float64), (len(arr),))
    chord = arr[:, -1] - arr[:, 0]
    norm = np.linalg.norm(chord, axis=1, keepdims=True)
    axis = np.where(norm > 1e-9, chord / np.maximum(norm, 1e-12), np.array([0.0, 0.0, 1.0]))
    along = np.einsum("nlc,nc->nl", arr, axis)
    out = arr + ((s[:, None] - 1.0) * along)[..., None] * axis[:, None, :]
    return resample_prefix(out, 1.0)


def _normal_frames(local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit normals (N, L, 3) of each strand's tangent, smoothly varying along it."""
    t = np.gradient(local, axis=1)
    t /= np.maximum(np.linalg.norm(t, axis=2, keepdims=True), 1e-12)
    mean_t = t.mean(axis=1)
    ref = np.where((np.abs(mean_t[:, 2]) < 0.9)[:, None], np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    b1 = np.cross(t, ref[:, None, :])
    bad = np.linalg.norm(b1, axis=2, keepdims=True) < 1e-6
    b1 = np.where(bad, np.cross(t, np.array([0.0, 1.0, 0.0])), b1)
    b1 /= np.maximum(np.linalg.norm(b1, axis=2, keepdims=True), 1e-12)
    return b1, np.cross(t, b1)


def add_curliness(local: np.ndarray, radius: np.ndarray | float, period: np.ndarray | float,
                  phase: np.ndarray | float = 0.0, ramp: float = 0.015) -> np.ndarray:
    """Add a helix of ``radius`` and ``period`` (N,) metres around each strand, then re-sample.

    The helix is faded in quadratically over the first ``ramp`` metres so the root stays put.
    """
    arr = _check(local)
    n = len(arr)
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,))[:, None]
    per = np.broadcast_to(np.asarray(period, dtype=np.float64), (n,))[:, None]
    ph = np.broadcast_to(np.asarray(phase, dtype=np.float64), (n,))[:, None]
    s = arc_length(arr)
    b1, b2 = _normal_frames(arr)
    fade = np.clip(s / ramp, 0.0, 1.0) ** 2 if ramp > 0 else np.ones_like(s)
    ang = 2.0 * np.pi * s / per + ph
    out = arr + (r * fade)[..., None] * (np.cos(ang)[..., None] * b1 + np.sin(ang)[..., None] * b2)
    return resample_prefix(out, 1.0)


def cut(local: np.ndarray, fraction: np.ndarray | float) -> np.ndarray:
    """Keep the first ``fraction`` (N,) in (0, 1] of each strand's arc length, re-sampled to L points."""
    f = np.asarray(fraction, dtype=np.float64)
    if np.any((f <= 0) | (f > 1)):
        raise ValueError(f"prior/augment.py: cut fractions must lie in (0, 1], got min {f.min()} max {f.max()}")
    return resample_prefix(local, f)


def _draw(rng: np.random.Generator, n: int, cfg: AugmentConfig, per_strand: bool) -> dict[str, np.ndarray]:
    """Per-strand (or one shared, broadcast) augmentation parameters."""
    k = n if per_strand else 1
    rep = (lambda a: a) if per_strand else (lambda a: np.repeat(a, n))  # noqa: E731
    u = lambda lo_hi: rng.uniform(lo_hi[0], lo_hi[1], k)  # noqa: E731
    out = {
        "flip": rep(rng.random(k) < cfg.p_flip) if per_strand else np.zeros(n, bool),
        "rotate": rep(rng.random(k) < cfg.p_rotate) if per_strand else np.zeros(n, bool),
        "angle": rep(np.radians(rng.uniform(-cfg.rotate_max_deg, cfg.rotate_max_deg, k))),
        "stretch": rep(rng.random(k) < cfg.p_stretch), "scale": rep(u(cfg.stretch_range)),
        "curl": rep(rng.random(k) < cfg.p_curl), "radius": rep(u(cfg.curl_radius)),
        "period": rep(u(cfg.curl_period)), "phase": rep(rng.uniform(0, 2 * np.pi, k)),
        "cut": rep(rng.random(k) < cfg.p_cut), "fraction": rep(u(cfg.cut_range)),
    }
    return out


def _apply(arr: np.ndarray, prm: dict[str, np.ndarray], cfg: AugmentConfig) -> np.ndarray:
    out = arr.copy()
    if prm["cut"].any():
        m = prm["cut"]
        out[m] = cut(out[m], prm["fraction"][m])
    if prm["stretch"].any():
        m = prm["stretch"]
        out[m] = stretch(out[m], prm["scale"][m])
    if prm["curl"].any():
        m = prm["curl"]
        out[m] = add_curliness(out[m], prm["radius"][m], prm["period"][m], prm["phase"][m], cfg.curl_ramp)
    if prm["rotate"].any():
        m = prm["rotate"]
        out[m] = rotate_about_normal(out[m], prm["angle"][m])
    if prm["flip"].any():
        out[prm["flip"]] = flip(out[prm["flip"]])
    out[:, 0] = 0.0
    return out


def augment_strands(local: np.ndarray, rng: np.random.Generator, cfg: AugmentConfig | None = None) -> np.ndarray:
    """Independently augmented copies of (N, L, 3) aligned strands (float64, roots at 0)."""
    cfg = cfg or AugmentConfig()
    cfg.validate()
    arr = _check(local)
    return _apply(arr, _draw(rng, len(arr), cfg, per_strand=True), cfg)


def augment_hairstyle(local: np.ndarray, rng: np.random.Generator, cfg: AugmentConfig | None = None) -> np.ndarray:
    """One shared cut / stretch / curliness draw for all (N, L, 3) strands of a hairstyle; no flip or rotation."""
    cfg = cfg or AugmentConfig()
    cfg.validate()
    arr = _check(local)
    return _apply(arr, _draw(rng, len(arr), cfg, per_strand=False), cfg)
