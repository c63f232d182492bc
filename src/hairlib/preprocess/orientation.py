"""Gabor orientation maps: angle, variance and confidence per pixel (issue #3).

Neural Haircut supplement, "Datasets preprocessing" (H3DS): a bank of 180 real Gabor filters
G_b (sigma_x = 1.8, sigma_y = 2.4 px, frequency omega = 0.23 cycles/px, phase psi = 0,
b = i pi / 180), the orientation a = argmax_b |G_b * I| and

    Var[a] = sum_b |G_b * I| / sum_o |G_o * I| * min{|a - b|^2, |a - b + pi|^2, |a - b - pi|^2}

(rad^2); the training confidence is 1 / Var^2 (we cap it at ``confidence_cap``). As in the
official preprocessing (NeuralHaircut ``calc_orientation_maps.py``) the grey image
(0.2989 R + 0.5870 G + 0.1140 B, in [0, 1]) is first band-passed by a difference of Gaussians
(sigmas 0.4 and 10 px, 'nearest' borders, truncated at 4 sigma) and the Gabor filtering uses
periodic ('wrap') borders. Both methods here compute that same circular convolution:
"direct" (one cv2.filter2D per kernel, as the official script) and "fft" (the default). Each
pixel of G_b is a smooth pi-periodic function of b, so the bank is steerable to float32
precision with K = 31 angular harmonics, G_b = sum_k U[b, k] Q_k (U = [1, cos 2mb, sin 2mb],
m <= 15, discarded energy < 2^-25): "fft" convolves the image with the K basis kernels Q_k by
real FFTs (spectra cached per size; the whole image when its size is FFT-friendly, else
wrap-padded tiles of a fast size), then per cache-sized pixel block forms R = B U^T (the A
responses of each pixel, one matrix product), |R|, its argmax and sum, and Var as the dot
product of |R| with the row D[a] of the (A, A) table of squared angular distances.
benchmarks/bench_orientation.py, 512 x 512 on the shared 2-core machine at load ~5: "fft"
0.24 s wall (0.28 s CPU), "direct" 1.43 s, same angle on 99.99% of pixels.

ANGLE CONVENTION (the one constant every stage shares, see ``ANGLE_CONVENTION``): the
orientation of a line in the image is the angle from the image +y axis (downwards) rotating
towards the image +x axis (right), in the OpenCV image frame (x right, y down, pixels), taken
mod pi in [0, pi). Its unit direction is (dx, dy) = (sin a, cos a): a = 0 is a vertical line,
a = pi/2 a horizontal one, a = pi/4 runs from top-left to bottom-right. On screen (y down)
this sense is counter-clockwise. The official script builds skimage kernels with
theta = pi - b, whose stripes run along (sin b, cos b): its bins are this same angle.
"""

from __future__ import annotations

import functools
import json
import logging
import math
import os
import re
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from hairlib.io.images import read_image, write_image

log = logging.getLogger("hairlib.preprocess.orientation")

ANGLE_CONVENTION = ("angle from image +y (down) towards image +x (right), mod pi in [0, pi); "
                    "direction (dx, dy) = (sin a, cos a) in pixels")
VAR_UNIFORM = math.pi ** 2 / 12.0  # Var of a flat response (no information), rad^2
GREY_WEIGHTS = (0.2989, 0.5870, 0.1140)  # R, G, B, as the official rgb2gray
_STACK_BUDGET = 256 * 2 ** 20  # bytes: one tile's float32 response stack, (K or A, n0, n1)
_TILE = 1024  # largest output tile side when the whole image does not fit the budget
_RANK_TOL = 2.0 ** -25  # discarded relative energy of the bank's angular expansion (half float32 unit roundoff)
_WORKERS = max(1, min(8, os.cpu_count() or 1))  # FFT and reduction threads


def set_workers(threads: int | None) -> None:
    """FFT and reduction threads of this process (rule ``orientation`` passes its ``threads``);
    None restores the default (the CPU count, at most 8)."""
    global _WORKERS
    _WORKERS = max(1, int(threads)) if threads is not None else max(1, min(8, os.cpu_count() or 1))
_VIEW = re.compile(r"^(\d{3})\.png$")


@dataclass(frozen=True)
class OrientationConfig:
    """Gabor filter bank and post-processing settings (defaults: the paper's values); config key
    ``orientation`` (profiles in :mod:`hairlib.preprocess.orientation_config`)."""

    num_angles: int = 180
    """A, bins b = i pi / A, i = 0..A-1."""
    sigma_x: float = 1.8
    """Gaussian std across the stripes (along the carrier), pixels."""
    sigma_y: float = 2.4
    """Gaussian std along the stripes (the hair direction), pixels."""
    frequency: float = 0.23
    """carrier frequency omega, cycles per pixel (wavelength 1 / omega px)."""
    phase: float = 0.0
    """carrier phase offset psi, radians."""
    kernel_size: int = 17
    """odd side of every kernel; 17 = 2 ceil(3 max(sigma)) + 1 holds the whole 3-sigma box
    skimage's gabor_kernel uses for the official bank (its boxes vary with the angle, up to
    17 x 17; one square support treats every angle alike)."""
    dog: bool = True
    """apply the difference of Gaussians before filtering (official: yes)."""
    dog_sigmas: tuple[float, float] = (0.4, 10.0)
    """(fine, coarse) DoG sigmas, pixels."""
    confidence_cap: float = 1.0e4
    """confidence = min(1 / Var^2, cap). A clean noiseless grating at the bank's frequency gives
    Var ~ 0.09 rad^2 (1 / Var^2 ~ 115), finer gratings up to ~650, noise ~2.5; the cap only guards
    against degenerate Var -> 0 (the official loader has no cap, and its float16 Var = 0 gave inf)."""
    min_response: float = 1.0e-6
    """pixels whose sum_o |G_o * I| is below this (grey units) carry no signal: angle 0,
    Var = pi^2 / 12 (a flat response), confidence 0."""
    method: Literal["fft", "direct"] = "fft"
    """"fft" (default) or "direct" (per-kernel cv2.filter2D, slower, for checks)."""

    def validate(self) -> None:
        """Raise ValueError naming the config key of the offending field (``orientation.<field>``)."""
        def bad(key: str, msg: str) -> ValueError:
            return ValueError(f"config key 'orientation.{key}': {msg}, got {getattr(self, key)!r}")
        if int(self.num_angles) != self.num_angles or not 2 <= self.num_angles <= 255:
            raise bad("num_angles", "must be an integer in [2, 255]")
        for key in ("sigma_x", "sigma_y", "frequency", "confidence_cap"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise bad(key, "must be finite and > 0")
        if not math.isfinite(self.phase):
            raise bad("phase", "must be finite")
        if int(self.kernel_size) != self.kernel_size or self.kernel_size < 3 or self.kernel_size % 2 == 0:
            raise bad("kernel_size", "must be an odd integer >= 3")
        if len(self.dog_sigmas) != 2 or not all(math.isfinite(s) and s > 0 for s in self.dog_sigmas):
            raise bad("dog_sigmas", "must be two finite sigmas > 0")
        if not (math.isfinite(self.min_response) and self.min_response >= 0):
            raise bad("min_response", "must be finite and >= 0")
        if self.method not in ("fft", "direct"):
            raise bad("method", 'must be "fft" or "direct"')


@dataclass
class OrientationMap:
    """Per-pixel orientation of one view (all (H, W) float32, image frame of the view).

    Attributes:
        angle: a in [0, pi), radians, ``ANGLE_CONVENTION``.
        variance: Var[a], rad^2, in [0, pi^2 / 4].
        confidence: min(1 / Var^2, cap); 0 outside the mask and where there is no signal.
    """

    angle: np.ndarray
    variance: np.ndarray
    confidence: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.angle.shape)  # type: ignore[return-value]


# ----------------------------------------------------------------------------- convention

def angle_to_direction(angle: np.ndarray | float) -> np.ndarray:
    """(...,) angles (rad, ``ANGLE_CONVENTION``) -> (..., 2) unit (dx, dy) = (sin a, cos a), pixels."""
    a = np.asarray(angle, dtype=np.float64)
    return np.stack([np.sin(a), np.cos(a)], axis=-1)


def direction_to_angle(d: np.ndarray) -> np.ndarray:
    """(..., 2) image directions (dx, dy), any length > 0 -> (...,) angle in [0, pi), radians.

    d and -d give the same angle. Raises ValueError for a zero or non-finite vector.
    """
    d = np.asarray(d, dtype=np.float64)
    if d.ndim < 1 or d.shape[-1] != 2:
        raise ValueError(f"direction_to_angle: expected (..., 2) directions, got shape {d.shape}")
    n = np.hypot(d[..., 0], d[..., 1])
    if not np.all(np.isfinite(n)) or np.any(n == 0):
        raise ValueError("direction_to_angle: directions must be finite and non-zero")
    a = np.mod(np.arctan2(d[..., 0], d[..., 1]), math.pi)
    return np.where(a >= math.pi, 0.0, a)


def undirected_angle_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """min(|a - b| mod pi, pi - (|a - b| mod pi)): the angle between two lines, in [0, pi/2], rad."""
    d = np.mod(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64)), math.pi)
    return np.minimum(d, math.pi - d)


def strand_orientation_gt(points: np.ndarray, counts: np.ndarray, camera, depth: np.ndarray, *,
                          tol: float = 0.004, step_px: float = 0.25,
                          chunk: int = 2_000_000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ground-truth orientation map of strands seen by a camera: per-pixel doubled-angle mean
    of the visible projected segment directions (for evaluating Gabor maps on synthetic data).

    Every segment is projected and sampled every ``step_px`` pixels along its image length
    (the footprint a pixel integrates, not only segment midpoints); a sample is visible when
    its camera z lies within ``tol`` metres of ``depth`` at its pixel (nearest pixel centre).
    Per pixel the visible samples' angles a_k (``ANGLE_CONVENTION``) are averaged as
    (cos 2a, sin 2a), so a and a + pi agree and a weighted by projected length.

    Args:
        points: (P, 3) strand points, world, metres (strands concatenated, roots first).
        counts: (N,) points per strand (no segment joins two strands).
        camera: a ``hairlib.io.scene_types.Camera`` (OpenCV, pixel centres at integers).
        depth: (H, W) z-depth of the front-most surface, metres (inf: background).
        tol: visibility tolerance, metres.
        step_px: sample spacing along a projected segment, pixels.
        chunk: samples processed at a time (memory bound).
    Returns:
        angle: (H, W) float64 in [0, pi), NaN where no visible sample;
        coherence: (H, W) |mean (cos 2a, sin 2a)| in [0, 1] (1: one direction; low at
            crossings), NaN where none; count: (H, W) int64 visible samples.
    """
    pts = np.asarray(points, dtype=np.float64)
    cnt = np.asarray(counts, dtype=np.int64)
    depth = np.asarray(depth, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or int(cnt.sum()) != len(pts):
        raise ValueError(f"strand_orientation_gt: points (P, 3) and counts summing to P expected, got {pts.shape}, sum {int(cnt.sum())}")
    if depth.ndim != 2:
        raise ValueError(f"strand_orientation_gt: depth must be (H, W), got {depth.shape}")
    if not (tol > 0 and step_px > 0):
        raise ValueError("strand_orientation_gt: tol and step_px must be > 0")
    H, W = depth.shape
    c2 = np.zeros(H * W)
    s2 = np.zeros(H * W)
    n = np.zeros(H * W, np.int64)
    if len(pts) >= 2:
        ok = np.ones(len(pts) - 1, bool)
        ok[np.cumsum(cnt)[:-1][cnt[:-1] > 0] - 1] = False  # no segment across two strands
        p0, p1 = pts[:-1][ok], pts[1:][ok]
        (uv0, z0), (uv1, z1) = camera.project(p0), camera.project(p1)
        d = uv1 - uv0
        length = np.hypot(d[:, 0], d[:, 1])
        keep = (z0 > 0) & (z1 > 0) & np.isfinite(length) & (length > 1e-9)
        uv0, z0, z1, d, length = uv0[keep], z0[keep], z1[keep], d[keep], length[keep]
        ang = direction_to_angle(d) if len(d) else np.zeros(0)
        cos2, sin2 = np.cos(2 * ang), np.sin(2 * ang)
        ns = np.maximum(1, np.ceil(length / step_px)).astype(np.int64)
        ends = np.cumsum(ns)
        start = 0
        while start < len(ns):  # segment ranges of about ``chunk`` samples
            stop = max(start + 1, int(np.searchsorted(ends, ends[start] - ns[start] + chunk, side="right")))
            m = ns[start:stop]
            seg = np.repeat(np.arange(start, stop), m)
            k = np.arange(len(seg)) - np.repeat(np.cumsum(m) - m, m)
            t = (k + 0.5) / ns[seg]
            u = uv0[seg, 0] + t * d[seg, 0]
            v = uv0[seg, 1] + t * d[seg, 1]
            z = z0[seg] + t * (z1[seg] - z0[seg])
            col, row = np.rint(u).astype(np.int64), np.rint(v).astype(np.int64)
            inside = (col >= 0) & (col < W) & (row >= 0) & (row < H)
            pix = row[inside] * W + col[inside]
            vis = np.abs(z[inside] - depth.ravel()[pix]) < tol
            pix, sv = pix[vis], seg[inside][vis]
            c2 += np.bincount(pix, cos2[sv], H * W)
            s2 += np.bincount(pix, sin2[sv], H * W)
            n += np.bincount(pix, minlength=H * W)
            start = stop
    has = n > 0
    angle = np.full(H * W, np.nan)
    coherence = np.full(H * W, np.nan)
    angle[has] = np.mod(0.5 * np.arctan2(s2[has], c2[has]), math.pi)
    angle[has & (angle >= math.pi)] = 0.0
    coherence[has] = np.hypot(c2[has], s2[has]) / n[has]
    return angle.reshape(H, W), coherence.reshape(H, W), n.reshape(H, W)


# ----------------------------------------------------------------------------- filter bank

def _bank64(cfg: OrientationConfig) -> np.ndarray:
    """The bank of :func:`gabor_bank` in float64: (A, k, k)."""
    r = cfg.kernel_size // 2
    y, x = np.mgrid[-r:r + 1, -r:r + 1].astype(np.float64)
    b = (np.arange(cfg.num_angles) * math.pi / cfg.num_angles)[:, None, None]
    u = -x * np.cos(b) + y * np.sin(b)
    v = x * np.sin(b) + y * np.cos(b)
    env = np.exp(-0.5 * (u ** 2 / cfg.sigma_x ** 2 + v ** 2 / cfg.sigma_y ** 2)) / (2 * math.pi * cfg.sigma_x * cfg.sigma_y)
    return env * np.cos(2 * math.pi * cfg.frequency * u + cfg.phase)


def gabor_bank(config: OrientationConfig | None = None) -> np.ndarray:
    """The real Gabor kernels G_b, b = i pi / A: (A, k, k) float32, row = y (down), col = x.

    G_b(x, y) = exp(-(u^2 / sigma_x^2 + v^2 / sigma_y^2) / 2) / (2 pi sigma_x sigma_y)
                * cos(2 pi omega u + psi),
    u = -x cos b + y sin b (across the stripes), v = x sin b + y cos b (along them): the
    stripes run along (dx, dy) = (sin b, cos b), i.e. angle b in ``ANGLE_CONVENTION``. This is
    skimage's gabor_kernel(omega, theta = pi - b) as used by the official script.
    """
    cfg = config or OrientationConfig()
    cfg.validate()
    return _bank64(cfg).astype(np.float32)


@functools.lru_cache(maxsize=8)
def _basis(cfg: OrientationConfig) -> tuple[np.ndarray, np.ndarray]:
    """Steerable (angular Fourier) factorisation of the bank, exact to float32:
    G_b = sum_k U[b, k] Q_k.

    Every pixel of G_b is a smooth pi-periodic function of b, so its DFT over the A bins,
    F_m = sum_i G_{b_i} exp(-2 pi j m i / A), decays fast in m, and
    G_b = (F_0 + 2 sum_{m=1..M} (Re F_m cos(2 m b) - Im F_m sin(2 m b))) / A
    holds up to the energy of the harmonics above M. M is the smallest order whose discarded
    energy is below ``_RANK_TOL`` (relative Frobenius norm, under float32 rounding): M = 15,
    K = 2M + 1 = 31 for the paper's bank (its truncated SVD would need 30). Returns U (A, K)
    float32 [1, cos 2mb, sin 2mb] and Q (K, k, k) float64 (point symmetric like the G_b when
    psi = 0). When K would reach A, U = I and Q = the bank.
    """
    bank = _bank64(cfg)
    A, k = bank.shape[0], bank.shape[1]
    F = np.fft.rfft(bank.reshape(A, -1), axis=0)  # (A // 2 + 1, k^2)
    e = np.sum(np.abs(F) ** 2, axis=1)
    e[1:(A + 1) // 2] *= 2.0  # m and A - m (the Nyquist term of an even A appears once)
    tail = np.sqrt(np.cumsum(e[::-1])[::-1] / max(float(e.sum()), 1e-300))  # tail[m]: energy of orders >= m
    above = np.nonzero(np.append(tail, 0.0)[1:] <= _RANK_TOL)[0]  # above[0] = M: orders > M negligible
    M = int(above[0]) if above.size else A
    if 2 * M + 1 >= A:
        return np.eye(A, dtype=np.float32), bank
    m = np.arange(1, M + 1)
    ang = 2.0 * math.pi * np.outer(np.arange(A), m) / A  # = 2 m b
    U = np.concatenate([np.ones((A, 1)), np.cos(ang), np.sin(ang)], axis=1)
    Q = np.concatenate([F[:1].real, 2.0 * F[1:M + 1].real, -2.0 * F[1:M + 1].imag], axis=0) / A
    return np.ascontiguousarray(U, dtype=np.float32), Q.reshape(2 * M + 1, k, k)


@functools.lru_cache(maxsize=4)
def _spectra(cfg: OrientationConfig, n0: int, n1: int) -> np.ndarray:
    """rfft2 of the basis kernels Q_k (``_basis``) placed for circular convolution on an
    (n0, n1) grid: (K, n0, n1//2+1); real (float32) when the kernels are point-symmetric
    (psi = 0), else complex64."""
    q = _basis(cfg)[1]
    K, r = q.shape[0], cfg.kernel_size // 2
    if np.array_equal(q, q[:, ::-1, ::-1]):
        # point-symmetric kernels (psi = 0): the DFT is real,
        # S[ky, kx] = sum_{dy, dx} q[dy, dx] cos(2 pi (ky dy / n0 + kx dx / n1))
        #           = (Cy^T q Cx - Sy^T q Sx)[ky, kx], two batched float32 matrix products
        # (~7x faster than the FFTs below for the paper's bank on a 540 x 540 grid)
        d = np.arange(-r, r + 1, dtype=np.float64)
        ay = (2.0 * math.pi / n0) * np.outer(d, np.arange(n0))  # (k, n0)
        ax = (2.0 * math.pi / n1) * np.outer(d, np.arange(n1 // 2 + 1))  # (k, n1 // 2 + 1)
        q32 = q.astype(np.float32)
        cyt, syt = np.cos(ay).T.astype(np.float32), np.sin(ay).T.astype(np.float32)
        spec_r = np.matmul(cyt[None], q32 @ np.cos(ax).astype(np.float32))
        spec_r -= np.matmul(syt[None], q32 @ np.sin(ax).astype(np.float32))
        return np.ascontiguousarray(spec_r)
    # separable 2-D DFT of the k x k support (float64, ``chunk`` kernels at a time): rfft along
    # x of the k kernel rows wrapped onto the n1 grid, then those k rows wrapped onto the n0
    # grid and one FFT along y
    spec = np.empty((K, n0, n1 // 2 + 1), np.complex64)
    chunk = 8
    for c0 in range(0, K, chunk):
        qc = q[c0:c0 + chunk]
        rows = np.zeros((len(qc), 2 * r + 1, n1), np.float64)
        for dx in range(-r, r + 1):
            rows[:, :, dx % n1] += qc[:, :, dx + r]
        rows_f = np.fft.rfft(rows, axis=2)
        full = np.zeros((len(qc), n0, n1 // 2 + 1), np.complex128)
        for dy in range(-r, r + 1):
            full[:, dy % n0] += rows_f[:, dy + r]
        spec[c0:c0 + chunk] = np.fft.fft(full, axis=1)
    if np.abs(spec.imag).max() <= 1e-6 * max(float(np.abs(spec.real).max()), 1e-30):
        return np.ascontiguousarray(spec.real)
    return spec


def _fast_len(n: int) -> int:
    """Smallest 5-smooth length >= n (a fast real-FFT size, as ``scipy.fft.next_fast_len(n, real=True)``)."""
    best, p5 = 2 * max(int(n), 1), 1
    while p5 < 2 * n:
        p35 = p5
        while p35 < 2 * n:
            m = p35
            while m < n:
                m *= 2
            best = min(best, m)
            p35 *= 3
        p5 *= 5
    return best


# ----------------------------------------------------------------------------- filtering

def preprocess_grey(image: np.ndarray, config: OrientationConfig | None = None) -> np.ndarray:
    """(H, W, 3) uint8 RGB or (H, W) grey (uint8 or float, [0, 1]) -> (H, W) float32 filter input.

    Grey = 0.2989 R + 0.5870 G + 0.1140 B scaled to [0, 1], then (``config.dog``) the
    difference of Gaussians g_{0.4} * I - g_{10} * I with replicated borders.
    """
    cfg = config or OrientationConfig()
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8:
        grey = (img.astype(np.float32) @ np.asarray(GREY_WEIGHTS, np.float32)) / 255.0
    elif img.ndim == 2 and img.dtype == np.uint8:
        grey = img.astype(np.float32) / 255.0
    elif img.ndim == 2 and np.issubdtype(img.dtype, np.floating):
        grey = img.astype(np.float32)
        if not np.all(np.isfinite(grey)):
            raise ValueError("orientation_map: grey image has non-finite values")
    else:
        raise ValueError(f"orientation_map: expected (H, W, 3) uint8 RGB or (H, W) grey, got {img.dtype} {img.shape}")
    if grey.shape[0] < 1 or grey.shape[1] < 1:
        raise ValueError(f"orientation_map: empty image {img.shape}")
    if not cfg.dog:
        return np.ascontiguousarray(grey)

    def blur(s: float) -> np.ndarray:
        k = 2 * int(4.0 * s + 0.5) + 1  # scipy/skimage truncate = 4 sigma
        return cv2.GaussianBlur(grey, (k, k), sigmaX=s, sigmaY=s, borderType=cv2.BORDER_REPLICATE)

    return blur(cfg.dog_sigmas[0]) - blur(cfg.dog_sigmas[1])


def _responses_fft(patch: np.ndarray, cfg: OrientationConfig, off: tuple[int, int], size: tuple[int, int],
                   chunk: int = 8) -> np.ndarray:
    """Basis responses B_k = Q_k * patch (circular convolution of the (n0, n1) patch), cropped
    to rows off[0]..off[0]+size[0] and columns off[1]..off[1]+size[1]: (K, h * w) float32.

    The bank responses are then R_b = sum_k U[b, k] B_k (``_reduce``): K (31 for the paper's
    bank) inverse FFTs instead of A = 180. Products and inverse FFTs run ``chunk`` kernels at a
    time in each worker thread (memory: one (chunk, n0, n1 // 2 + 1) complex64 buffer per worker).
    """
    n0, n1 = patch.shape
    (o0, o1), (h, w) = off, size
    spec = _spectra(cfg, n0, n1)
    fi = np.fft.rfft2(patch)  # float32 in, complex64 out (numpy >= 2)
    K = spec.shape[0]
    out = np.empty((K, h, w), np.float32)

    def run(c0: int) -> None:
        prod = fi[None] * spec[c0:c0 + chunk]
        out[c0:c0 + len(prod)] = np.fft.irfft2(prod, s=(n0, n1))[:, o0:o0 + h, o1:o1 + w]

    # chunks in ``_WORKERS`` threads (numpy's FFT releases the GIL); numpy.fft rather than
    # scipy.fft: importing scipy.fft costs ~0.7 s of CPU, more than the whole 512 x 512 map
    with ThreadPoolExecutor(max(1, _WORKERS)) as pool:
        list(pool.map(run, range(0, K, chunk)))
    return out.reshape(K, h * w)


def _responses_direct(patch: np.ndarray, cfg: OrientationConfig, halo: int) -> np.ndarray:
    """Convolution (flipped kernel, cv2.filter2D is a correlation) of a patch that already
    carries ``halo`` >= kernel radius wrapped pixels per side, one cv2.filter2D per kernel (the
    official way): the signed bank responses R_b, (A, h * w) float32, h = n0 - 2 halo."""
    bank = gabor_bank(cfg)
    h, w = patch.shape[0] - 2 * halo, patch.shape[1] - 2 * halo
    out = np.empty((cfg.num_angles, h, w), np.float32)
    for i, k in enumerate(bank):
        full = cv2.filter2D(patch, cv2.CV_32F, np.ascontiguousarray(k[::-1, ::-1]), borderType=cv2.BORDER_CONSTANT)
        out[i] = full[halo:halo + h, halo:halo + w]
    return out.reshape(cfg.num_angles, h * w)


@functools.lru_cache(maxsize=8)
def _dist2_table(A: int) -> np.ndarray:
    """(A, A) float32 table D[a, b] = min{|a - b|, |a - b +- pi|}^2 (rad^2) for bins a, b."""
    i = np.arange(A)
    d = np.abs(i[:, None] - i[None, :])
    return ((np.minimum(d, A - d) * (math.pi / A)) ** 2).astype(np.float32)


def _reduce(stack: np.ndarray, U: np.ndarray | None, A: int,
            block_px: int = 1024) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pixel: bin of the largest |R_b|, the paper's Var[a] and sum_b |R_b|.

    Args:
        stack: (K, N) float32 basis responses B_k (with ``U``), or (A, N) bank responses R_b
            (``U`` None), N pixels.
        U: (A, K) float32 mixing matrix, R_b = sum_k U[b, k] B_k.
        A: number of bins.
    Returns:
        idx (N,) int32 first bin of max |R_b|; Var (N,) float32 rad^2,
        sum_b |R_b| D[a, b] / sum_b |R_b| (NaN where the sum is 0); total (N,) float32 sum_b |R_b|.

    Pixel blocks of ``block_px`` (cache-sized): R = B^T U^T as a (block, A) matrix (numpy matmul),
    |R| in place, argmax along the contiguous bin axis, and Var as one dot product per pixel of
    |R| with the gathered table row D[a]; blocks run in ``_WORKERS`` threads (all these
    calls release the GIL).
    """
    N = stack.shape[1]
    idx = np.empty(N, np.int32)
    var = np.empty(N, np.float32)
    total = np.empty(N, np.float32)
    table = _dist2_table(A)
    ut = None if U is None else np.ascontiguousarray(U.T)

    def run(p: int) -> None:
        q = min(p + block_px, N)
        if ut is None:
            r = np.ascontiguousarray(stack[:, p:q].T)
        else:
            r = stack[:, p:q].T @ ut
        np.abs(r, out=r)
        i = np.argmax(r, axis=1)
        t = np.einsum("ij->i", r)  # 4x faster than r.sum(axis=1) on (block, A) rows
        v = np.einsum("ij,ij->i", table[i], r)
        with np.errstate(divide="ignore", invalid="ignore"):
            var[p:q] = v / t
        idx[p:q], total[p:q] = i, t

    # Always in pool threads, each product single-threaded on its caller (one BLAS thread): on the
    # shared 2-core machine a threaded BLAS (torch.mm earlier, numpy's OpenBLAS now) called from
    # several threads at once took 5x longer, its thread team spinning while descheduled.
    with threadpool_limits(limits=1, user_api="blas"), ThreadPoolExecutor(max(1, _WORKERS)) as pool:
        list(pool.map(run, range(0, N, block_px)))
    return idx, var, total


def _tiles(H: int, W: int, depth: int, r: int) -> tuple[int, int]:
    """Tile side (rows, cols) for an H x W image so that one patch's (depth, th + 2r, tw + 2r)
    float32 stack stays within ``_STACK_BUDGET`` and no side exceeds ``_TILE``; tiles are split
    evenly (every axis cut into ceil(H / t) near-equal parts)."""
    t = max(8, min(_TILE, int(math.isqrt(max(_STACK_BUDGET // (4 * depth), 1))) - 2 * r))
    ny, nx = -(-H // t), -(-W // t)
    return -(-H // ny), -(-W // nx)


def orientation_map(image: np.ndarray, config: OrientationConfig | None = None,
                    mask: np.ndarray | None = None) -> OrientationMap:
    """Gabor orientation, variance and confidence of one image.

    Args:
        image: (H, W, 3) uint8 RGB or (H, W) grey (uint8, or float in [0, 1]).
        config: filter bank settings (default: the paper's).
        mask: optional (H, W) hair mask (bool or float in [0, 1]); pixels with mask < 0.5 get
            angle 0, Var = pi^2 / 12, confidence 0. The filtering itself ignores the mask.
    Returns:
        OrientationMap of (H, W) float32 arrays in the image frame.
    Raises:
        ValueError for a bad image, mask or config (the message names the problem).
    """
    cfg = config or OrientationConfig()
    cfg.validate()
    grey = preprocess_grey(image, cfg)
    H, W = grey.shape
    hair = None
    if mask is not None:
        mk = np.asarray(mask)
        if mk.shape != (H, W):
            raise ValueError(f"orientation_map: mask shape {mk.shape} differs from image shape {(H, W)}")
        mkf = mk.astype(np.float32)
        if not np.all(np.isfinite(mkf)) or mkf.min() < 0 or mkf.max() > 1:
            raise ValueError("orientation_map: mask values must be finite and in [0, 1]")
        hair = mkf >= 0.5
    A, r = cfg.num_angles, cfg.kernel_size // 2
    idx = np.zeros((H, W), np.int32)
    var = np.zeros((H, W), np.float32)
    total = np.zeros((H, W), np.float32)
    if cfg.method == "fft":
        U = _basis(cfg)[0]
        depth = U.shape[1] if U.shape[1] < A else A
        U = U if U.shape[1] < A else None
        if depth * H * W * 4 <= _STACK_BUDGET and _fast_len(H) == H and _fast_len(W) == W:
            th, tw, n0, n1, src = H, W, H, W, grey  # one FFT of the whole image: exactly 'wrap'
            off = (0, 0)
        else:  # wrap-padded tiles of a fast FFT size: the first r rows / cols are the halo
            th, tw = _tiles(H, W, depth, r)
            n0, n1 = _fast_len(th + 2 * r), _fast_len(tw + 2 * r)
            src = np.pad(grey, ((r, n0 - r), (r, n1 - r)), mode="wrap")
            off = (r, r)
    else:
        U = None
        th, tw = (H, W) if A * (H + 2 * r) * (W + 2 * r) * 4 <= _STACK_BUDGET else _tiles(H, W, A, r)
        n0, n1 = th + 2 * r, tw + 2 * r
        src = np.pad(grey, ((r, n0 - r), (r, n1 - r)), mode="wrap")
    for y in range(0, H, th):
        for x in range(0, W, tw):
            h, w = min(th, H - y), min(tw, W - x)
            if cfg.method == "fft":
                patch = np.ascontiguousarray(src[y:y + n0, x:x + n1])
                stack = _responses_fft(patch, cfg, off, (h, w))
            else:
                patch = np.ascontiguousarray(src[y:y + h + 2 * r, x:x + w + 2 * r])
                stack = _responses_direct(patch, cfg, r)
            i, v, s = _reduce(stack, U, A)
            idx[y:y + h, x:x + w] = i.reshape(h, w)
            var[y:y + h, x:x + w] = v.reshape(h, w)
            total[y:y + h, x:x + w] = s.reshape(h, w)
    valid = total > cfg.min_response
    if hair is not None:
        valid &= hair
    angle = np.where(valid, idx * np.float32(math.pi / A), 0).astype(np.float32)
    var = np.where(valid, var, VAR_UNIFORM).astype(np.float32)
    with np.errstate(divide="ignore"):
        conf = np.where(valid, np.minimum(1.0 / np.square(var.astype(np.float64)), cfg.confidence_cap), 0.0)
    return OrientationMap(angle=angle, variance=var, confidence=conf.astype(np.float32))


# ----------------------------------------------------------------------------- files

def save_orientation(path: str | Path, omap: OrientationMap, config: OrientationConfig | None = None) -> None:
    """Write angle / variance / confidence (float32 (H, W)) to an .npz, plus the config as JSON."""
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"{path}: orientation maps are written as .npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    extra = {"config_json": np.array(json.dumps(asdict(config)))} if config is not None else {}
    np.savez_compressed(path, angle=omap.angle.astype(np.float32), variance=omap.variance.astype(np.float32),
                        confidence=omap.confidence.astype(np.float32), convention=np.array(ANGLE_CONVENTION), **extra)


def load_orientation(path: str | Path) -> OrientationMap:
    """Read an .npz written by :func:`save_orientation`; ValueError names the file and key."""
    path = Path(path)
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise ValueError(f"{path}: not a readable .npz orientation map ({e})") from e
    with data:
        out = {}
        for key in ("angle", "variance", "confidence"):
            if key not in data:
                raise ValueError(f"{path}: missing key '{key}'")
            arr = data[key]
            if arr.ndim != 2 or not np.issubdtype(arr.dtype, np.floating) or not np.all(np.isfinite(arr)):
                raise ValueError(f"{path}: key '{key}' must be a finite (H, W) float array, got {arr.dtype} {arr.shape}")
            out[key] = arr.astype(np.float32)
    if not out["angle"].shape == out["variance"].shape == out["confidence"].shape:
        raise ValueError(f"{path}: keys 'angle', 'variance', 'confidence' have different shapes")
    if out["angle"].min() < 0 or out["angle"].max() >= math.pi:
        raise ValueError(f"{path}: key 'angle' must lie in [0, pi)")
    if out["variance"].min() < 0 or out["confidence"].min() < 0:
        raise ValueError(f"{path}: keys 'variance' and 'confidence' must be >= 0")
    return OrientationMap(**out)


def orientation_preview(omap: OrientationMap, mask: np.ndarray | None = None,
                        conf_scale: float | None = None) -> np.ndarray:
    """(H, W, 3) uint8 RGB colour wheel: hue = 2 a (a and a + pi share a colour; hue 0 = red is
    a vertical line, cyan a horizontal one), brightness = clip(confidence / conf_scale, 0, 1)
    (default scale: the 99th percentile of the confidence on the mask), black where mask < 0.5."""
    H, W = omap.shape
    show = np.ones((H, W), bool) if mask is None else np.asarray(mask, np.float32) >= 0.5
    if show.shape != (H, W):
        raise ValueError(f"orientation_preview: mask shape {show.shape} differs from map shape {(H, W)}")
    conf = omap.confidence.astype(np.float32)
    if conf_scale is None:
        vals = conf[show & (conf > 0)]
        conf_scale = float(np.percentile(vals, 99)) if vals.size else 1.0
    val = np.clip(conf / max(conf_scale, 1e-12), 0, 1) * 255.0
    # OpenCV's 8-bit hue is (hue in degrees) / 2, so hue = 2 a is H = a in degrees, 0..179
    hsv = np.stack([np.clip(np.floor(np.degrees(omap.angle)), 0, 179), np.full((H, W), 255.0),
                    np.where(show, np.round(val), 0)], -1).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


def compute_orientation_dir(scene_dir: str | Path, out_dir: str | Path, config: OrientationConfig | None = None, *,
                            masks_dir: str | Path | None) -> None:
    """Orientation maps of every view: <scene>/images/NNN.png, masked by <masks_dir>/hair/NNN.png
    -> <out>/NNN.npz (angle, variance, confidence; ``save_orientation``) and <out>/NNN.png preview.

    Args:
        masks_dir: the masks rule's output (``results/{subject}/masks``): the only mask input; every
            view needs its hair mask. ``None`` computes unmasked maps (explicitly; the workflow never
            passes None).
    Raises:
        ValueError naming the file: missing images folder, no views, a corrupt image; a view whose
        hair mask is missing, corrupt or of another size than its image (naming the view and file).
    """
    from hairlib.io.masks import read_view_mask

    cfg = config or OrientationConfig()
    cfg.validate()
    scene_dir, out_dir = Path(scene_dir), Path(out_dir)
    img_dir = scene_dir / "images"
    if not img_dir.is_dir():
        raise ValueError(f"{img_dir}: missing images folder")
    views = sorted(p for p in img_dir.iterdir() if _VIEW.match(p.name))
    if not views:
        raise ValueError(f"{img_dir}: no views (expected 000.png, 001.png, ...)")
    if masks_dir is not None and not Path(masks_dir).is_dir():
        raise ValueError(f"{masks_dir}: masks folder not found (the masks rule's output)")
    out_dir.mkdir(parents=True, exist_ok=True)
    for k, path in enumerate(views):
        t0 = time.perf_counter()
        image = read_image(path)
        mask = None if masks_dir is None else read_view_mask(masks_dir, "hair", path.stem, image.shape[:2])
        omap = orientation_map(image, cfg, mask)
        save_orientation(out_dir / f"{path.stem}.npz", omap, cfg)
        write_image(out_dir / f"{path.stem}.png", orientation_preview(omap, mask))
        log.info("orientation %d/%d %s: %dx%d in %.2f s", k + 1, len(views), path.name,
                 image.shape[1], image.shape[0], time.perf_counter() - t0)
