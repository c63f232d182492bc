"""Latent scalp textures Z (64, R, R) of hairstyles (supplement, "Hairstyle diffusion model").

Texel (i, j) of an R x R texture sits at scalp UV (u, v) = ((j + 0.5) / R, (i + 0.5) / R): row
index i follows v, column index j follows u. A hairstyle is re-rooted onto the texel centres
by nearest-neighbour interpolation in UV (each on-scalp texel takes the aligned strand, in
its face's TBN frame, of the strand whose root is nearest in UV), and every texel's strand is
encoded by the strand VAE's encoder E (z = z_mu). Texels off the scalp are zero and masked.

Z_LR = {z_ij | i = s_i + 8q, j = s_j + 8r, q, r = 0..31} for offsets s_i, s_j in [0, 7]: the
64 offsets partition the 256 x 256 texture into 64 disjoint 32 x 32 textures.

The texture dataset (:func:`build_texture_dataset`) is stored compactly: since every texel
is a copy of one strand's code, an ``.npz`` holds the strand codes ``latents`` (M, 64) and
per texture an ``index`` (R, R) into them (-1 off the scalp).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from scipy.spatial import cKDTree

from hairlib.head.model import HeadModel
from hairlib.io.strandset import StrandSet, resample_strands
from hairlib.prior.alignment import align_strands, scalp_frames, unalign_strands

LATENT_DIM = 64
_EPS = 1e-9


@dataclass
class ScalpGrid:
    """Texel centres of an R x R scalp texture on a (shaped) head.

    Attributes:
        points: (R, R, 3) float64 world positions (metres, FLAME frame), NaN off the scalp.
        mask: (R, R) bool, True where the texel centre lies in a scalp UV triangle.
        face_idx: (R, R) int64 index into ``head.f`` of that triangle, -1 off the scalp.
        uv: (R, R, 2) texel-centre UV.
    """

    points: np.ndarray
    mask: np.ndarray
    face_idx: np.ndarray
    uv: np.ndarray


def texel_uv(resolution: int) -> np.ndarray:
    """(R, R, 2) UV of texel centres: [..., 0] = u = (j + 0.5) / R, [..., 1] = v = (i + 0.5) / R."""
    c = (np.arange(resolution) + 0.5) / resolution
    vv, uu = np.meshgrid(c, c, indexing="ij")
    return np.stack([uu, vv], -1)


def _rasterize(uv_tri: np.ndarray, resolution: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Texels (flat indices), their triangle rows and barycentrics for (F, 3, 2) UV triangles."""
    r = resolution
    lo = np.clip(np.ceil(uv_tri.min(1) * r - 0.5 - 1e-7), 0, r - 1).astype(np.int64)  # (F, 2) (j, i)
    hi = np.clip(np.floor(uv_tri.max(1) * r - 0.5 + 1e-7), -1, r - 1).astype(np.int64)
    w, h = np.maximum(hi[:, 0] - lo[:, 0] + 1, 0), np.maximum(hi[:, 1] - lo[:, 1] + 1, 0)
    n = w * h
    tri = np.repeat(np.arange(len(uv_tri)), n)
    k = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
    jj = lo[tri, 0] + k % np.maximum(w[tri], 1)
    ii = lo[tri, 1] + k // np.maximum(w[tri], 1)
    p = np.stack([(jj + 0.5) / r, (ii + 0.5) / r], 1)
    a, b, c = uv_tri[tri, 0], uv_tri[tri, 1], uv_tri[tri, 2]
    e1, e2, q = b - a, c - a, p - a
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    safe = np.where(np.abs(det) > 1e-18, det, 1.0)
    l1 = (q[:, 0] * e2[:, 1] - q[:, 1] * e2[:, 0]) / safe
    l2 = (e1[:, 0] * q[:, 1] - e1[:, 1] * q[:, 0]) / safe
    bary = np.stack([1 - l1 - l2, l1, l2], 1)
    ok = (np.abs(det) > 1e-18) & (bary.min(1) >= -_EPS)
    flat = ii[ok] * r + jj[ok]
    first = np.unique(flat, return_index=True)[1]  # a texel on a shared edge keeps one triangle
    return flat[first], tri[ok][first], bary[ok][first]


def scalp_grid(head: HeadModel, vertices: np.ndarray | None = None, resolution: int = 256) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World positions of the texel centres of an R x R scalp texture (barycentric lookup in UV).

    Args:
        head: the head model (``scalp_faces``, ``scalp_uv``).
        vertices: (V, 3) shaped/posed vertices, metres; default the template.
        resolution: R.
    Returns:
        grid_points (R, R, 3) float64 metres (NaN off the scalp), mask (R, R) bool,
        face_idx (R, R) int64 into ``head.f`` (-1 off the scalp).
    """
    g = scalp_grid_full(head, vertices, resolution)
    return g.points, g.mask, g.face_idx


def scalp_grid_full(head: HeadModel, vertices: np.ndarray | None = None, resolution: int = 256) -> ScalpGrid:
    """:func:`scalp_grid` as a :class:`ScalpGrid` (also carries the texel UV)."""
    if not 8 <= int(resolution) <= 4096:
        raise ValueError(f"prior/textures.py: resolution must be in [8, 4096], got {resolution}")
    verts = head.v_template if vertices is None else np.asarray(vertices, dtype=np.float64)
    if verts.shape != head.v_template.shape:
        raise ValueError(f"prior/textures.py: vertices {verts.shape}, expected {head.v_template.shape}")
    r = int(resolution)
    faces = head.f[head.scalp_faces]
    uv_tri = head.scalp_uv[faces]
    if not np.isfinite(uv_tri).all():
        raise ValueError("prior/textures.py: head.scalp_uv has NaN on a scalp face")
    flat, rows, bary = _rasterize(uv_tri, r)
    points = np.full((r * r, 3), np.nan)
    points[flat] = np.einsum("nk,nkc->nc", bary, verts[faces[rows]])
    mask = np.zeros(r * r, bool)
    mask[flat] = True
    face_idx = np.full(r * r, -1, np.int64)
    face_idx[flat] = head.scalp_faces[rows]
    return ScalpGrid(points.reshape(r, r, 3), mask.reshape(r, r), face_idx.reshape(r, r), texel_uv(r))


def subsample_texture(Z, s_i: int, s_j: int, factor: int = 8):
    """Z_LR = Z[..., s_i::factor, s_j::factor] (the paper's i = s_i + 8q, j = s_j + 8r).

    Works on numpy arrays and torch tensors of shape (..., R, R) with R divisible by factor.
    """
    if not (0 <= int(s_i) < factor and 0 <= int(s_j) < factor):
        raise ValueError(f"prior/textures.py: offsets ({s_i}, {s_j}) not in [0, {factor - 1}]")
    if Z.shape[-1] % factor or Z.shape[-2] % factor:
        raise ValueError(f"prior/textures.py: texture {tuple(Z.shape)} not divisible by {factor}")
    return Z[..., int(s_i)::factor, int(s_j)::factor]


def _as_array(strands, num_points: int) -> np.ndarray:
    if isinstance(strands, StrandSet):
        if strands.num_strands == 0:
            raise ValueError("prior/textures.py: hairstyle has no strands")
        ss = strands if strands.is_uniform and int(strands.counts[0]) == num_points else resample_strands(strands, num_points)
        return ss.as_array().astype(np.float64)
    arr = np.asarray(strands, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[-1] != 3 or len(arr) == 0:
        raise ValueError(f"prior/textures.py: strands must be (N, L, 3) or a StrandSet, got {arr.shape}")
    if arr.shape[1] != num_points:
        arr = resample_strands(StrandSet.from_array(arr), num_points).as_array().astype(np.float64)
    return arr


def _root_uv(head: HeadModel, frames, face_idx: np.ndarray, roots: np.ndarray) -> np.ndarray:
    """(N, 2) UV of roots projected into their scalp faces (barycentric, clamped to the face)."""
    tri = frames.triangles[frames.rows(face_idx)]
    e1, e2, q = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], roots - tri[:, 0]
    d11, d12, d22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    q1, q2 = (q * e1).sum(1), (q * e2).sum(1)
    det = np.maximum(d11 * d22 - d12 * d12, 1e-30)
    l1, l2 = (d22 * q1 - d12 * q2) / det, (d11 * q2 - d12 * q1) / det
    bary = np.clip(np.stack([1 - l1 - l2, l1, l2], 1), 0, None)
    bary /= np.maximum(bary.sum(1, keepdims=True), 1e-12)
    return np.einsum("nk,nkc->nc", bary, head.scalp_uv[head.f[face_idx]])


def texture_index(strands, head: HeadModel, vertices: np.ndarray | None = None, resolution: int = 256,
                  num_points: int = 100, grid: ScalpGrid | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest-neighbour re-rooting of a hairstyle onto the texel grid.

    Returns:
        index (R, R) int64: the strand (row of ``local``) each on-scalp texel takes, -1 off;
        local (N, L, 3) float64 strands aligned in their roots' TBN frames (metres);
        mask (R, R) bool.
    """
    arr = _as_array(strands, num_points)
    frames = scalp_frames(head, vertices)
    grid = grid or scalp_grid_full(head, vertices, resolution)
    local, face_idx, roots = align_strands(arr, frames)
    nn = cKDTree(_root_uv(head, frames, face_idx, roots)).query(grid.uv[grid.mask])[1]
    index = np.full(grid.mask.shape, -1, np.int64)
    index[grid.mask] = nn
    return index, local, grid.mask


@torch.no_grad()
def encode_local(vae, local: np.ndarray, batch: int = 4096) -> np.ndarray:
    """(N, 64) float32 z_mu = E(local strands (N, L, 3) metres) with ``vae.encode``."""
    p = next(iter(vae.parameters()), None)
    device = p.device if p is not None else torch.device("cpu")
    out = []
    was_training = getattr(vae, "training", False)
    if hasattr(vae, "eval"):
        vae.eval()  # BatchNorm running statistics: codes independent of the batch
    try:
        for a in range(0, len(local), batch):
            x = torch.as_tensor(np.asarray(local[a:a + batch]), dtype=torch.float32, device=device)
            out.append(vae.encode(x)[0].float().cpu().numpy())
    finally:
        if hasattr(vae, "train"):
            vae.train(was_training)
    z = np.concatenate(out, 0) if out else np.zeros((0, LATENT_DIM), np.float32)
    if z.ndim != 2 or not np.isfinite(z).all():
        raise ValueError(f"prior/textures.py: encoder returned {z.shape} codes (or non-finite values)")
    return z


def hairstyle_to_texture(strands_world, head: HeadModel, vertices: np.ndarray | None, vae, resolution: int = 256,
                         batch: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """Latent texture of a hairstyle.

    Args:
        strands_world: StrandSet or (N, L, 3) world strands (metres, FLAME frame, root first);
            resampled to ``vae.num_points`` (default 100) points.
        vae: strand VAE with ``encode(points (B, L, 3)) -> (z_mu, z_logsigma)``.
    Returns:
        Z (C, R, R) float32 with C the code size (64), zero off the scalp; mask (R, R) bool.
    """
    index, local, mask = texture_index(strands_world, head, vertices, resolution, int(getattr(vae, "num_points", 100)))
    z = encode_local(vae, local, batch)
    Z = np.zeros((z.shape[1],) + mask.shape, np.float32)
    Z[:, mask] = z[index[mask]].T
    return Z, mask


@torch.no_grad()
def texture_to_strands(Z, mask: np.ndarray, head: HeadModel, vertices: np.ndarray | None, vae, *,
                       grid_resolution: int | None = None, offset: tuple[int, int] = (0, 0),
                       batch: int = 4096) -> StrandSet:
    """Decode every on-scalp texel of Z into a world strand rooted at its texel centre.

    Args:
        Z: (C, r, r) texture (numpy or torch). With ``grid_resolution`` R = factor * r it is
            the subsample at ``offset`` (s_i, s_j) of an R x R texture (texel (q, t) sits at
            full texel (s_i + factor q, s_j + factor t)); default R = r.
        mask: (r, r) bool, texels to decode (and'ed with the scalp coverage).
        vae: with ``decode(z (B, C)) -> (B, L, 3)`` local strands (metres, root at 0).
    Returns:
        StrandSet of the decoded strands (world, metres), texels in row-major order.
    """
    Zn = Z.detach().float().cpu().numpy() if torch.is_tensor(Z) else np.asarray(Z, np.float32)
    if Zn.ndim != 3 or Zn.shape[1] != Zn.shape[2]:
        raise ValueError(f"prior/textures.py: Z must be (C, r, r), got {Zn.shape}")
    r = Zn.shape[1]
    big = int(grid_resolution or r)
    if big % r:
        raise ValueError(f"prior/textures.py: grid_resolution {big} is not a multiple of the texture size {r}")
    g = scalp_grid_full(head, vertices, big)
    f = big // r
    sl = (slice(offset[0], None, f), slice(offset[1], None, f))
    pts, face_idx = g.points[sl], g.face_idx[sl]
    m = np.asarray(mask, bool)
    if m.shape != (r, r):
        raise ValueError(f"prior/textures.py: mask {m.shape} does not match Z {Zn.shape}")
    m = m & g.mask[sl]
    codes = Zn[:, m].T
    return _decode_rooted(codes, pts[m], face_idx[m], head, vertices, vae, batch)


def _decode_rooted(codes, roots: np.ndarray, face_idx: np.ndarray, head: HeadModel, vertices: np.ndarray | None,
                   vae, batch: int) -> StrandSet:
    """Decode (N, C) codes with ``vae.decode`` in batches and root them at ``roots`` (world,
    metres) in the TBN frames of their scalp faces ``face_idx``."""
    p = next(iter(vae.parameters()), None)
    device = p.device if p is not None else torch.device("cpu")
    codes = torch.as_tensor(codes, dtype=torch.float32)
    local = [vae.decode(codes[a:a + batch].to(device)).float().cpu().numpy() for a in range(0, len(codes), batch)]
    if not local:
        return StrandSet.from_list([])
    world = unalign_strands(np.concatenate(local, 0), scalp_frames(head, vertices), roots, face_idx)
    return StrandSet.from_array(world.astype(np.float32))


@torch.no_grad()
def texture_to_random_strands(Z, mask: np.ndarray, head: HeadModel, vertices: np.ndarray | None, vae, *,
                              num_strands: int = 1024, grid_resolution: int = 256, offset: tuple[int, int] = (4, 4),
                              seed: int = 0, batch: int = 4096) -> StrandSet:
    """Decode ``num_strands`` strands rooted at random on-scalp texels of the R x R grid.

    Z (C, r, r) is a full texture (r = R = ``grid_resolution``) or a subsample at ``offset``
    (r = R / factor, e.g. a 32 x 32 Z_LR of the diffusion prior): then each full-grid texel
    takes the mask-normalised bilinear interpolation of the on-scalp texels of Z around it
    (texel (q, t) of Z sits at full texel (s_i + factor q, s_j + factor t)), so codes off the
    scalp -- unconstrained in a diffusion sample -- never leak in. ``mask`` (r, r) marks the
    valid texels of Z (and'ed with the scalp coverage). Texels are drawn without replacement
    (all of them when fewer than ``num_strands`` lie on the scalp).

    Returns:
        StrandSet (world, metres) of min(num_strands, on-scalp texels) strands.
    """
    Zt = (Z.detach() if torch.is_tensor(Z) else torch.as_tensor(np.asarray(Z, np.float32))).float().cpu()
    if Zt.ndim != 3 or Zt.shape[1] != Zt.shape[2]:
        raise ValueError(f"prior/textures.py: Z must be (C, r, r), got {tuple(Zt.shape)}")
    r, big = int(Zt.shape[1]), int(grid_resolution)
    if big % r:
        raise ValueError(f"prior/textures.py: grid_resolution {big} is not a multiple of the texture size {r}")
    g = scalp_grid_full(head, vertices, big)
    f = big // r
    m_lr = torch.as_tensor(np.asarray(mask, bool))
    if tuple(m_lr.shape) != (r, r):
        raise ValueError(f"prior/textures.py: mask {tuple(m_lr.shape)} does not match Z {tuple(Zt.shape)}")
    if f == 1:
        full, ok = Zt, (m_lr.numpy() & g.mask)
    else:
        m_lr = m_lr & torch.as_tensor(g.mask[offset[0]::f, offset[1]::f])
        # full texel i has LR coordinate (i - s_i) / f; sample Z there with bilinear weights
        coords = [(torch.arange(big, dtype=torch.float32) - float(o)) / f for o in offset]
        gi, gj = torch.meshgrid(coords[0], coords[1], indexing="ij")
        grid = torch.stack([gj / (r - 1) * 2 - 1, gi / (r - 1) * 2 - 1], -1)[None]  # x = column, y = row
        w = m_lr.float()[None, None]
        num = torch.nn.functional.grid_sample((Zt * w[0])[None], grid, mode="bilinear", align_corners=True,
                                              padding_mode="border")[0]
        den = torch.nn.functional.grid_sample(w, grid, mode="bilinear", align_corners=True, padding_mode="border")[0, 0]
        full = num / den.clamp_min(1e-6)
        ok = g.mask & (den.numpy() > 1e-3)
    cand = np.flatnonzero(ok.reshape(-1))
    rng = np.random.default_rng(int(seed))
    pick = np.sort(rng.choice(cand, min(int(num_strands), len(cand)), replace=False)) if len(cand) else cand
    codes = full.reshape(full.shape[0], -1)[:, torch.as_tensor(pick)].T.contiguous()
    return _decode_rooted(codes, g.points.reshape(-1, 3)[pick], g.face_idx.reshape(-1)[pick], head, vertices, vae,
                          batch)


# ----------------------------------------------------------------- dataset
def build_texture_dataset(out_npz: str | Path, hairstyles: Sequence, vae, head: HeadModel,
                          vertices: np.ndarray | None = None, *, resolution: int = 256, num_augment: int = 2,
                          seed: int = 0, batch: int = 4096, augment_config=None) -> Path:
    """Textures of training hairstyles plus whole-hairstyle augmentations (rule ``hairstyle_textures``).

    Each hairstyle gives 1 + ``num_augment`` textures: the original and copies augmented with
    :func:`hairlib.prior.augment.augment_hairstyle` (one shared cut / stretch / curliness draw
    per hairstyle; no rotation, no flip) applied to the aligned strands before encoding.

    Writes an ``.npz`` with ``latents`` (M, C) float32 strand codes, ``index`` (T, R, R) int32
    rows of ``latents`` per texel (-1 off the scalp), ``mask`` (R, R) bool, ``hairstyle_id``
    (T,) int64 source hairstyle of each texture, ``augmented`` (T,) bool, ``meta_json``.
    """
    from hairlib.prior.augment import augment_hairstyle

    if len(hairstyles) == 0:
        raise ValueError(f"{out_npz}: build_texture_dataset got no hairstyles")
    if num_augment < 0:
        raise ValueError(f"{out_npz}: num_augment must be >= 0, got {num_augment}")
    rng = np.random.default_rng(seed)
    grid = scalp_grid_full(head, vertices, resolution)
    num_points = int(getattr(vae, "num_points", 100))
    latents, index, hid, aug, offset = [], [], [], [], 0
    for h, strands in enumerate(hairstyles):
        idx, local, mask = texture_index(strands, head, vertices, resolution, num_points, grid)
        used = np.unique(idx[mask])  # encode only the strands some texel takes
        remap = np.full(len(local), -1, np.int64)
        remap[used] = np.arange(len(used))
        for a in range(1 + num_augment):
            loc = local[used] if a == 0 else augment_hairstyle(local[used], rng, augment_config)
            z = encode_local(vae, loc, batch)
            tex = np.full(mask.shape, -1, np.int32)
            tex[mask] = remap[idx[mask]] + offset
            latents.append(z)
            index.append(tex)
            hid.append(h)
            aug.append(a > 0)
            offset += len(z)
    out = Path(out_npz)
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"resolution": int(resolution), "num_hairstyles": len(hairstyles), "num_augment": int(num_augment),
            "seed": int(seed), "num_points": num_points}
    np.savez_compressed(out, latents=np.concatenate(latents).astype(np.float32), index=np.stack(index),
                        mask=grid.mask, hairstyle_id=np.array(hid, np.int64), augmented=np.array(aug),
                        meta_json=np.array(json.dumps(meta)))
    return out


class TextureDataset:
    """The ``.npz`` of :func:`build_texture_dataset`: T latent textures (C, R, R) stored compactly."""

    KEYS = ("latents", "index", "mask", "hairstyle_id")

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            data = np.load(self.path, allow_pickle=False)
        except Exception as exc:  # noqa: BLE001 - re-raised naming the file
            raise ValueError(f"{self.path}: cannot read texture dataset ({type(exc).__name__}: {exc})") from exc
        for k in self.KEYS:
            if k not in data:
                raise ValueError(f"{self.path}: texture dataset lacks key {k!r}")
        self.latents = data["latents"].astype(np.float32)
        self.index = data["index"].astype(np.int64)
        self.mask = data["mask"].astype(bool)
        self.hairstyle_id = data["hairstyle_id"].astype(np.int64)
        self.meta = json.loads(str(data["meta_json"])) if "meta_json" in data else {}
        if self.latents.ndim != 2 or self.index.ndim != 3 or self.index.shape[1:] != self.mask.shape:
            raise ValueError(f"{self.path}: key 'index' {self.index.shape} / 'mask' {self.mask.shape} / "
                             f"'latents' {self.latents.shape} are inconsistent")
        if self.index.max() >= len(self.latents) or (self.index[:, self.mask] < 0).any():
            raise ValueError(f"{self.path}: key 'index' points outside 'latents' or misses on-scalp texels")
        if len(self.hairstyle_id) != len(self.index):
            raise ValueError(f"{self.path}: key 'hairstyle_id' has {len(self.hairstyle_id)} rows for {len(self.index)} textures")

    def __len__(self) -> int:
        return len(self.index)

    @property
    def resolution(self) -> int:
        return int(self.mask.shape[0])

    def texture(self, t: int) -> np.ndarray:
        """(C, R, R) float32 texture t (zeros off the scalp)."""
        Z = np.zeros((self.latents.shape[1],) + self.mask.shape, np.float32)
        Z[:, self.mask] = self.latents[self.index[t][self.mask]].T
        return Z

    def batch(self, tex: np.ndarray, offsets: np.ndarray, factor: int = 8) -> tuple[torch.Tensor, torch.Tensor]:
        """Z_LR of textures ``tex`` (B,) at ``offsets`` (B, 2): (B, C, r, r) float32 and (B, r, r) bool masks."""
        rows = np.stack([subsample_texture(self.index[t], i, j, factor) for t, (i, j) in zip(tex, offsets)])
        masks = np.stack([subsample_texture(self.mask, i, j, factor) for i, j in offsets])
        z = self.latents[np.maximum(rows, 0)] * masks[..., None]  # (B, r, r, C)
        return torch.from_numpy(np.ascontiguousarray(z.transpose(0, 3, 1, 2))), torch.from_numpy(masks)

    def on_scalp_latents(self, textures: np.ndarray | None = None) -> np.ndarray:
        """(K, C) codes of every on-scalp texel of the given textures (default all), with repeats."""
        t = np.arange(len(self)) if textures is None else np.asarray(textures)
        return self.latents[self.index[t][:, self.mask].ravel()]
