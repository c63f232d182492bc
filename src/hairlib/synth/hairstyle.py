"""Procedural hairstyles grown on a bust: physics-lite, vectorised over strands.

Pipeline of :func:`generate_hairstyle` (all metres, in the head model's FLAME frame):
  1. roots area-uniform on the scalp (:func:`sample_scalp_roots`), lifted 0.2 mm off it;
  2. per-strand length from the length class (clump members drift towards their guide's);
  3. growth of a centre line in ``GROW_STEPS`` segments: the direction starts as the scalp
     normal blended with a combing direction away from the parting, then bends towards
     -y (gravity) increasingly along the strand; every new point is pushed outside the
     whole bust (head and shoulders) by the collider with a clearance of ``margin`` plus
     the curl amplitude;
  4. clumping: centre lines pulled towards a guide strand's, increasingly towards the tip;
  5. on a dense copy: waves (planar sinusoid, amplitude 5-8 mm, period 4-8 cm) or curls
     (helix, radius 4-8 mm, period 1.5-3 cm) and low-frequency noise, faded in from the root.
     Waves are coherent in locks (:func:`wave_parameters`): every strand takes its clump
     guide's amplitude, period and phase, the guides' values are smooth random fields over
     the root positions (correlation length ``WAVE_COHERENCE``), and each strand adds a small
     jitter (``HairstyleParams.wave_jitter``); per strand the values stay uniform over the
     ranges above. Phases count from an offset per strand (:func:`lock_offsets`) that puts
     the crests of lock members side by side, not at equal arc lengths from their roots;
  6. cut at the strand's length and arc-length resampled to ``num_points``;
  7. a final collision pass so that no point lies inside the bust (ray-parity checked).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np
import trimesh
from scipy.spatial import cKDTree
from scipy.special import ndtr, ndtri

from hairlib.head.model import HeadModel
from hairlib.io.strandset import StrandSet
from hairlib.synth.collision import BustCollider

LENGTH_RANGES: dict[str, tuple[float, float]] = {"short": (0.04, 0.10), "medium": (0.12, 0.25), "long": (0.28, 0.45)}
WAVE_AMPLITUDE, WAVE_PERIOD = (0.005, 0.008), (0.04, 0.08)
CURL_RADIUS, CURL_PERIOD = (0.004, 0.008), (0.015, 0.03)
GROW_STEPS = 64
ROOT_LIFT = 2e-4  # roots sit this far outside the scalp so inside tests are unambiguous
ROOT_RAMP = 0.006  # the clearance grows from ROOT_LIFT to its full value over this arc length
GRAVITY = 22.0  # 1/m, rate at which the direction turns towards -y (x 0.6 at the root, x 1.4 at the tip)
HUG, HUG_RANGE = 12.0, 0.012  # 1/m turn rate towards the surface, metres over which it fades
WAVE_COHERENCE = 0.05  # metres, correlation length over the scalp of the guides' wave / curl parameters
_FIELD_FEATURES = 64  # random Fourier features per smooth field
_CHUNK = 4000


@dataclass
class HairstyleParams:
    """Parameters of a procedural hairstyle (see the module docstring)."""

    style: Literal["straight", "wavy", "curly"] = "straight"
    length: Literal["short", "medium", "long"] = "medium"
    num_strands: int = 10000
    num_points: int = 100
    parting: Literal["none", "center", "left", "right"] = "left"
    clumping: float = 0.3
    noise: float = 0.3
    seed: int = 0
    margin: float = 0.0015  # clearance from the bust, metres
    # per-strand deviation from its lock's wave / curl: std (radians) of the phase offset from
    # the guide's, and of the phase drift the period jitter adds by the tip (amplitude: relative
    # std wave_jitter / 2); 0 = lock members wave exactly together
    wave_jitter: float = 0.1

    def validate(self) -> None:
        """Raise ValueError naming the bad field."""
        where = "hairlib.synth.hairstyle: HairstyleParams"
        choices = {"style": ("straight", "wavy", "curly"), "length": tuple(LENGTH_RANGES),
                   "parting": ("none", "center", "left", "right")}
        for key, allowed in choices.items():
            if getattr(self, key) not in allowed:
                raise ValueError(f"{where}.{key}: {getattr(self, key)!r} not in {allowed}")
        if not 1 <= int(self.num_strands) <= 1_000_000:
            raise ValueError(f"{where}.num_strands: {self.num_strands} not in [1, 1e6]")
        if not 2 <= int(self.num_points) <= 10_000:
            raise ValueError(f"{where}.num_points: {self.num_points} not in [2, 1e4]")
        for key in ("clumping", "noise", "wave_jitter"):
            if not 0.0 <= float(getattr(self, key)) <= 1.0:
                raise ValueError(f"{where}.{key}: {getattr(self, key)} not in [0, 1]")
        if not 0.0 <= self.margin <= 0.01:
            raise ValueError(f"{where}.margin: {self.margin} not in [0, 0.01] m")


# ------------------------------------------------------------- strand helpers
def _unit(v: np.ndarray, fallback: np.ndarray | None = None) -> np.ndarray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    out = v / np.maximum(norm, 1e-12)
    if fallback is not None:
        out = np.where(norm > 1e-6, out, fallback)
    return out


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def comb_directions(roots: np.ndarray, normals: np.ndarray, centre: np.ndarray, parting: str) -> np.ndarray:
    """(N, 3) unit combing directions tangent to the scalp at (N, 3) roots.

    Behind the crown hair is combed down; in front of it, away from the parting line
    (x = 0 "center", x = +2.5 cm "left" = subject's left, -2.5 cm "right") and back over
    the head, or straight back for "none". A small radial term makes a whorl at the crown.
    """
    rel = roots - centre
    down = np.array([0.0, -1.0, 0.0])
    crown = centre + np.array([0.0, 0.12, -0.04])
    outward = _unit(np.stack([rel[:, 0], np.zeros(len(rel)), rel[:, 2]], 1))
    tangent = lambda v: v - np.einsum("nc,nc->n", v, normals)[:, None] * normals  # noqa: E731
    to_crown = _unit(tangent(crown - roots))
    front = (_smoothstep(-0.04, 0.03, rel[:, 2]) * _smoothstep(-0.01, 0.04, rel[:, 1]))[:, None]
    if parting == "none":
        comb = (1 - front) * down + front * 1.2 * to_crown
    else:
        xp = {"center": 0.0, "left": 0.025, "right": -0.025}[parting]
        side = np.where(rel[:, 0] >= xp, 1.0, -1.0)[:, None] * np.array([1.0, 0.0, 0.0])
        comb = (1 - front) * down + front * (1.4 * side + 0.7 * to_crown)
    comb = tangent(comb + 0.25 * outward)
    return _unit(comb, fallback=_unit(tangent(outward + 1e-3 * down)))


def upsample_strands(lines: np.ndarray, dense_n: int) -> tuple[np.ndarray, np.ndarray]:
    """Linear upsampling of (m, G, 3) polylines to (m, dense_n, 3) and their arc length (m, dense_n)."""
    g = lines.shape[1]
    t = np.linspace(0.0, g - 1, dense_n)
    i0 = np.minimum(np.floor(t).astype(np.int64), g - 2)
    w = (t - i0)[None, :, None]
    dense = lines[:, i0] * (1 - w) + lines[:, i0 + 1] * w
    seg = np.linalg.norm(np.diff(dense, axis=1), axis=2)
    return dense, np.concatenate([np.zeros((len(dense), 1)), np.cumsum(seg, 1)], 1)


def strand_frames(dense: np.ndarray, root_normals: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit tangent t and normals b1, b2 (each (m, n, 3)); b1 stays near the root's lateral axis."""
    t = _unit(np.gradient(dense, axis=1), fallback=np.array([0.0, -1.0, 0.0]))
    r = _unit(np.cross(root_normals, t[:, 0]), fallback=np.array([1.0, 0.0, 0.0]))[:, None, :]
    b1 = r - np.einsum("mnc,mnc->mn", np.broadcast_to(r, t.shape), t)[..., None] * t
    alt = np.cross(t, np.array([0.0, 0.0, 1.0]))
    b1 = _unit(b1, fallback=_unit(alt, fallback=np.array([1.0, 0.0, 0.0])))
    return t, b1, np.cross(t, b1)


def _interp_arc(dense: np.ndarray, s: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Points at arc lengths ``targets`` (m, L) along (m, n, 3) polylines with arc length s (m, n)."""
    m, n = s.shape
    big = float(s[:, -1].max()) + 1.0
    rows = np.arange(m)[:, None] * big
    idx = np.searchsorted((s + rows).ravel(), (targets + rows).ravel(), side="right").reshape(targets.shape)
    idx = np.clip(idx - 1 - np.arange(m)[:, None] * n, 0, n - 2)
    s0, s1 = np.take_along_axis(s, idx, 1), np.take_along_axis(s, idx + 1, 1)
    w = np.clip((targets - s0) / np.maximum(s1 - s0, 1e-12), 0.0, 1.0)[..., None]
    p0 = np.take_along_axis(dense, idx[..., None], 1)
    p1 = np.take_along_axis(dense, idx[..., None] + 1, 1)
    return p0 + w * (p1 - p0)


def cut_and_resample(dense: np.ndarray, length: np.ndarray, num_points: int) -> np.ndarray:
    """Cut (m, n, 3) polylines so that their ``num_points``-point arc-length resampling has
    polyline length ``length`` (m,) metres (or the whole strand when it is shorter)."""
    seg = np.linalg.norm(np.diff(dense, axis=1), axis=2)
    s = np.concatenate([np.zeros((len(dense), 1)), np.cumsum(seg, 1)], 1)
    total = s[:, -1]
    cut = np.minimum(length, total)
    u = np.linspace(0.0, 1.0, num_points)[None, :]
    for _ in range(4):
        res = _interp_arc(dense, s, cut[:, None] * u)
        got = np.linalg.norm(np.diff(res, axis=1), axis=2).sum(1)
        cut = np.minimum(total, cut * length / np.maximum(got, 1e-9))
    return _interp_arc(dense, s, cut[:, None] * u)


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    return np.asarray(trimesh.Trimesh(vertices, faces, process=False).vertex_normals, dtype=np.float64)


def sample_scalp_roots(
    head: HeadModel, vertices: np.ndarray | None, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Area-uniform samples on the scalp of ``vertices`` (default: the template).

    Returns:
        roots (n, 3) on the surface, metres; normals (n, 3) unit, interpolated vertex
        normals; uv (n, 2) scalp UV; face_idx (n,) indices into ``head.f``.
    """
    verts = head.v_template if vertices is None else np.asarray(vertices, dtype=np.float64)
    if verts.shape != head.v_template.shape:
        raise ValueError(f"hairlib.synth.hairstyle: vertices {verts.shape}, expected {head.v_template.shape}")
    if n < 0:
        raise ValueError(f"hairlib.synth.hairstyle: n must be >= 0, got {n}")
    faces = head.f[head.scalp_faces]
    tri = verts[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    pick = rng.choice(len(faces), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    bary = np.stack([1.0 - s, s * (1.0 - r2), s * r2], 1)
    roots = np.einsum("nk,nkc->nc", bary, tri[pick])
    vn = _vertex_normals(verts, head.f)
    normals = np.einsum("nk,nkc->nc", bary, vn[faces[pick]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    uv = np.einsum("nk,nkc->nc", bary, head.scalp_uv[faces[pick]])
    return roots, normals, uv, head.scalp_faces[pick]


def smooth_fields(points: np.ndarray, rng: np.random.Generator, count: int, length: float = WAVE_COHERENCE,
                  features: int = _FIELD_FEATURES) -> np.ndarray:
    """(count, m) independent smooth random fields at (m, 3) ``points`` (metres).

    Random Fourier features z(x) = sqrt(2 / K) sum_k cos(w_k . x + b_k), w_k ~ N(0, I / length^2),
    b_k ~ U(0, 2 pi): approximately Gaussian with zero mean, unit variance and covariance
    exp(-|x - x'|^2 / (2 length^2)), so values at points much closer than ``length`` agree.
    """
    w = rng.normal(scale=1.0 / length, size=(count, features, 3))
    b = rng.uniform(0.0, 2 * np.pi, size=(count, features, 1))
    return np.sqrt(2.0 / features) * np.cos(w @ np.asarray(points, np.float64).T + b).sum(1)


def wave_parameters(style: str, roots: np.ndarray, guide_of: np.ndarray, length: np.ndarray, wave_jitter: float,
                    field_rng: np.random.Generator, jitter_u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-strand wave / curl amplitude (m), period (m) and phase (rad), each (N,), coherent in locks.

    The guides' values are smooth fields of their root positions (:func:`smooth_fields`,
    mapped through the normal CDF onto the style's ranges, so each is uniform over
    ``WAVE_AMPLITUDE`` / ``WAVE_PERIOD`` or ``CURL_RADIUS`` / ``CURL_PERIOD``, and the phase over
    [0, 2 pi)); every strand takes its guide's (``guide_of`` (N,) strand indices) plus a jitter:
    phase + wave_jitter * e1, period * (1 + wave_jitter * period / (2 pi length) * e2) (a phase
    drift of std ``wave_jitter`` by the tip, ``length`` (N,) metres), amplitude
    * (1 + wave_jitter / 2 * e3), clipped to the ranges; e3, e2, e1 = normal quantiles of the
    rows of the (3, N) uniforms ``jitter_u``. Straight hair: amplitude 0, period 1, phase 0.
    """
    n = len(roots)
    if style == "straight":
        return np.zeros(n), np.ones(n), np.zeros(n)
    amp_rng, per_rng = {"wavy": (WAVE_AMPLITUDE, WAVE_PERIOD), "curly": (CURL_RADIUS, CURL_PERIOD)}[style]
    guides = np.unique(guide_of)
    u = np.full((3, n), np.nan)
    u[:, guides] = ndtr(smooth_fields(roots[guides], field_rng, 3))
    u = u[:, guide_of]
    e = ndtri(np.clip(jitter_u, 1e-12, 1 - 1e-12))
    amp = np.clip((amp_rng[0] + (amp_rng[1] - amp_rng[0]) * u[0]) * (1 + 0.5 * wave_jitter * e[0]), *amp_rng)
    period = per_rng[0] + (per_rng[1] - per_rng[0]) * u[1]
    period = np.clip(period * (1 + wave_jitter * period / (2 * np.pi * length) * e[1]), *per_rng)
    phase = np.mod(2 * np.pi * u[2] + wave_jitter * e[2], 2 * np.pi)
    return amp, period, phase


def lock_offsets(lines: np.ndarray, guide_of: np.ndarray, ref: int = GROW_STEPS // 4) -> np.ndarray:
    """(N,) arc-length offsets (m) that line the waves of a lock up in space.

    For strand i with guide g (``guide_of`` (N,)), the point of i's centre line (``lines``
    (N, K, 3), metres) nearest to g's point ``ref`` lies at arc s_i on i and s_g on g; the offset
    is s_i - s_g, so that phases counted from it put crests of lock members side by side
    rather than at equal distances from roots that sit at different places on the scalp.
    """
    n, k, _ = lines.shape
    out = np.empty(n)
    for a in range(0, n, _CHUNK):
        b = min(n, a + _CHUNK)
        ln = lines[a:b]
        p = lines[guide_of[a:b], ref][:, None, :]
        d = np.diff(ln, axis=1)
        seg2 = np.maximum(np.einsum("mkc,mkc->mk", d, d), 1e-18)
        t = np.clip(np.einsum("mkc,mkc->mk", p - ln[:, :-1], d) / seg2, 0.0, 1.0)
        dist2 = np.linalg.norm(ln[:, :-1] + t[..., None] * d - p, axis=2)
        j = np.argmin(dist2, 1)
        seg = np.sqrt(seg2)
        s_i = np.concatenate([np.zeros((b - a, 1)), np.cumsum(seg, 1)], 1)[np.arange(b - a), j] \
            + t[np.arange(b - a), j] * seg[np.arange(b - a), j]
        gl = lines[guide_of[a:b]]
        s_g = np.linalg.norm(np.diff(gl[:, : ref + 1], axis=1), axis=2).sum(1)
        out[a:b] = s_i - s_g
    return out


def _grow(collider: BustCollider, roots: np.ndarray, d0: np.ndarray, seg: np.ndarray,
          kappa: np.ndarray, clearance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, GROW_STEPS + 1, 3) centre lines of N strands with segment lengths ``seg`` (N,),
    and (N, GROW_STEPS) lower bounds of the grown points' signed distances.

    Per step the direction turns towards -y at rate ``kappa * (0.6 + 0.8 s/L)`` (1/m) and,
    within ``HUG_RANGE`` of the bust, towards the surface at rate ``HUG`` (hair lies on the
    head where gravity presses it on); new points closer than their clearance (ramped up
    from ``ROOT_LIFT`` over ``ROOT_RAMP``) are pushed out along the surface normal.
    """
    n = len(roots)
    pts = np.empty((n, GROW_STEPS + 1, 3))
    pts[:, 0] = roots
    dist = np.empty((n, GROW_STEPS))
    d, down = d0.copy(), np.array([0.0, -1.0, 0.0])
    bound = float(clearance.max()) + HUG_RANGE
    sd, nrm = collider.query(roots, bound=bound)
    for k in range(1, GROW_STEPS + 1):
        frac = (k - 1) / GROW_STEPS
        press = np.clip(1.0 - (sd - clearance) / HUG_RANGE, 0.0, 1.0)
        d = d + (seg * kappa * (0.6 + 0.8 * frac))[:, None] * down - (seg * HUG * press)[:, None] * nrm
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        p = pts[:, k - 1] + seg[:, None] * d
        sd, nrm = collider.query(p, bound=bound)
        need = ROOT_LIFT + (clearance - ROOT_LIFT) * np.minimum(1.0, k * seg / ROOT_RAMP)
        hit = sd < need
        if hit.any():
            p[hit] += (need[hit] - sd[hit])[:, None] * nrm[hit]
            step = p[hit] - pts[hit, k - 1]
            d[hit] = step / np.maximum(np.linalg.norm(step, axis=1, keepdims=True), 1e-12)
            sd[hit] = need[hit]
        pts[:, k] = p
        dist[:, k - 1] = sd
    return pts, dist


def generate_hairstyle(head: HeadModel, params: HairstyleParams, vertices: np.ndarray | None = None) -> StrandSet:
    """Grow a hairstyle on ``head`` (shaped ``vertices`` if given, else the template).

    Returns:
        StrandSet of ``num_strands`` strands x ``num_points`` points (float32 metres, the
        head's frame, root first, on the scalp), ``info`` a JSON string of the parameters.
        Deterministic for ``params.seed``.
    """
    params.validate()
    rng = np.random.default_rng(params.seed)
    verts = head.v_template if vertices is None else np.asarray(vertices, dtype=np.float64)
    if verts.shape != head.v_template.shape:
        raise ValueError(f"hairlib.synth.hairstyle: vertices {verts.shape}, expected {head.v_template.shape}")
    n, npts = int(params.num_strands), int(params.num_points)
    collider = BustCollider(verts, head.f)
    roots, normals, _, face_idx = sample_scalp_roots(head, verts, n, rng)
    roots = roots + ROOT_LIFT * collider.mesh.face_normals[face_idx]

    lo, hi = LENGTH_RANGES[params.length]
    length = rng.uniform(lo + 0.04 * (hi - lo), hi - 0.04 * (hi - lo), n)
    n_guides = max(1, min(n, n // 40))
    guide_ids = np.sort(rng.choice(n, n_guides, replace=False))
    guide_of = guide_ids[cKDTree(roots[guide_ids]).query(roots)[1]]
    length = length + 0.7 * params.clumping * (length[guide_of] - length)

    # wave / curl parameters, coherent in locks. The main stream draws 4N numbers here as it
    # always has (3N are the jitter), so that the rest of a seed's hairstyle, straight hair
    # entirely, is unchanged; the fields have their own stream.
    style = params.style
    jitter_u = rng.random((4, n))[:3]
    field_rng = np.random.default_rng([int(params.seed), 0x5EED])
    amp, period, phase = wave_parameters(style, roots, guide_of, length, float(params.wave_jitter), field_rng, jitter_u)
    slope = 2 * np.pi * amp / period
    stretch = np.sqrt(1 + slope**2) if style == "curly" else 1 + (slope**2) / 4
    centre_len = 1.5 * length / stretch  # spare length: cut to ``length`` after curls/clumping

    centre = head.meta.get("head_center", verts[np.unique(head.f[head.scalp_faces])].mean(0))
    comb = comb_directions(roots, normals, np.asarray(centre, np.float64), params.parting)
    tilt = 0.45 if params.length == "short" else 0.3
    d0 = tilt * normals + (1 - tilt) * comb + params.noise * 0.25 * rng.normal(size=(n, 3))
    d0 /= np.linalg.norm(d0, axis=1, keepdims=True)
    kappa = GRAVITY * (1 + params.noise * 0.3 * rng.uniform(-1, 1, n))
    clearance = params.margin + amp + 0.0036 * params.noise + 0.0005  # covers curl + noise offsets
    lines, dist = _grow(collider, roots, d0, centre_len / GROW_STEPS, kappa, clearance)

    w = (np.arange(GROW_STEPS + 1) / GROW_STEPS) ** 1.5
    shift = 0.85 * params.clumping * w[None, :, None] * (lines[guide_of] - lines)
    lines += shift
    lines[:, 0] = roots
    # clumping may have pulled lines in: re-push the points it moved by more than their slack
    ramp = np.minimum(1.0, np.arange(1, GROW_STEPS + 1)[None, :] * (centre_len / GROW_STEPS)[:, None] / ROOT_RAMP)
    need = ROOT_LIFT + (clearance[:, None] - ROOT_LIFT) * ramp
    risky = np.flatnonzero((dist - np.linalg.norm(shift[:, 1:], axis=2) < need).ravel())
    flat = lines[:, 1:].reshape(-1, 3)
    flat[risky] = collider.push_out(flat[risky], need.ravel()[risky])
    lines[:, 1:] = flat.reshape(n, GROW_STEPS, 3)
    if style != "straight":
        phase = phase - 2 * np.pi * lock_offsets(lines, guide_of) / period

    dense_n = max(2 * npts, 3 * GROW_STEPS)
    noise_amp = 0.0025 * params.noise * rng.uniform(0.5, 1.0, (n, 2))
    noise_per = rng.uniform(0.05, 0.15, (n, 2))
    noise_ph = rng.uniform(0, 2 * np.pi, (n, 2))
    out = np.empty((n, npts, 3))
    for a in range(0, n, _CHUNK):
        b = min(n, a + _CHUNK)
        dense, s = upsample_strands(lines[a:b], dense_n)
        _, b1, b2 = strand_frames(dense, normals[a:b])
        ph = 2 * np.pi * s / period[a:b, None] + phase[a:b, None]
        if style == "wavy":
            ramp = np.clip(s / 0.02, 0, 1)[..., None] ** 2
            dense += ramp * (amp[a:b, None] * np.sin(ph))[..., None] * b1
        elif style == "curly":
            ramp = np.clip(s / 0.012, 0, 1)[..., None] ** 2
            dense += ramp * amp[a:b, None, None] * (np.cos(ph)[..., None] * b1 + np.sin(ph)[..., None] * b2)
        if params.noise > 0:
            ramp = np.clip(s / 0.03, 0, 1)[..., None]
            nz = noise_amp[a:b, None, :] * np.sin(2 * np.pi * s[..., None] / noise_per[a:b, None, :] + noise_ph[a:b, None, :])
            dense += ramp * (nz[..., :1] * b1 + nz[..., 1:] * b2)
        out[a:b] = cut_and_resample(dense, length[a:b], npts)

    out[:, 0] = collider.ensure_outside(out[:, 0], ROOT_LIFT)
    seg = np.linalg.norm(np.diff(out, axis=1), axis=2)
    margin = ROOT_LIFT + (params.margin - ROOT_LIFT) * np.clip(np.cumsum(seg, 1) / ROOT_RAMP, 0, 1)
    out[:, 1:] = collider.ensure_outside(out[:, 1:].reshape(-1, 3), margin.ravel()).reshape(n, npts - 1, 3)
    info = json.dumps({"generator": "hairlib.synth.hairstyle", **asdict(params)})
    return StrandSet.from_array(out.astype(np.float32), info=info)
