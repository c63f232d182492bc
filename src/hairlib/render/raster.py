"""Differentiable soft rasteriser of triangle meshes in plain torch (PyTorch3D does not install here).

Semantics follow PyTorch3D's ``rasterize_meshes`` + ``softmax_rgb_blend`` (FINDINGS.md):

* distances are measured in PyTorch3D's NDC units: one pixel is ``2 / min(H, W)`` NDC units, so
  ``blur_radius`` (a squared NDC distance, 1e-4 in the paper) and ``sigma`` mean what they mean
  there. Per pixel and face, d = signed squared distance from the pixel centre to the face's
  screen triangle (negative inside), kept if inside or d < blur_radius; the K nearest in depth
  are kept (``faces_per_pixel``), chosen without gradients (:mod:`hairlib.render.binning`);
* for those K faces the distance, the barycentrics and the depth are recomputed differentiably;
  depth z is the camera-frame depth along the optical axis (scene units), interpolated with
  screen barycentrics clipped to the face (PyTorch3D's default with blur; perspective correction
  off as in the official Neural Haircut rasteriser, switchable);
* p = sigmoid(-d / sigma); silhouette = 1 - prod_k (1 - p_k);
  z_inv = (zfar - z) / (zfar - znear); w_k = p_k exp((z_inv_k - max_k z_inv) / gamma);
  delta = max(exp((eps - max z_inv) / gamma), eps); features = (sum w c + delta bg) / (sum w + delta).
  ``features`` is not multiplied by the silhouette (the official shader multiplies; do it yourself).

The occluder (the bust) is opaque and contributes nothing itself: it is hard-rasterised first and
every face behind its depth at a pixel is dropped there, before the K nearest are chosen (the
official shader drops hair faces behind a head face in the K-list; here the occluder blocks only
where it covers the pixel centre, and does not use up K slots).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch

from hairlib.geometry.cameras import CameraBatch
from hairlib.render.binning import (barycentric, interpolate_depth, point_segment_dist2, point_triangle_dist2,
                                    select_k_nearest)

BLEND_EPS = 1e-10


@dataclass
class RasterOutput:
    """What a rasterisation gives, for one view of H x W pixels with K faces per pixel.

    features: (H, W, C) blended features (soft) or nearest-face features (hard); background
        where no face.
    silhouette: (H, W) soft coverage 1 - prod(1 - p) (soft), 0/1 coverage (hard).
    depth: (H, W) depth of the nearest face at the pixel, scene units; -1 where empty.
    face_idx: (H, W, K) int64 face indices sorted by depth, -1 where empty.
    dists: (H, W, K) signed squared NDC distances (negative inside); 0 where empty.
    zbuf: (H, W, K) depths, scene units; -1 where empty.
    bary: (H, W, K, 3) barycentrics used for depth and features (clipped); 0 where empty.
    probs: (H, W, K) sigmoid probabilities p; 0 where empty.
    occluder_depth: (H, W) depth of the occluder, +inf where it does not cover; None without one.
    """

    features: torch.Tensor
    silhouette: torch.Tensor
    depth: torch.Tensor
    face_idx: torch.Tensor
    dists: torch.Tensor
    zbuf: torch.Tensor
    bary: torch.Tensor
    probs: torch.Tensor
    occluder_depth: torch.Tensor | None = None


def camera_for_size(cam: CameraBatch, image_size: tuple[int, int]) -> CameraBatch:
    """The camera rescaled to render ``image_size`` = (H, W) pixels (intrinsics scaled about pixel
    corners, so that pixel centres at integers keep their meaning); the same camera if it matches."""
    H, W = int(image_size[0]), int(image_size[1])
    if H <= 0 or W <= 0:
        raise ValueError(f"image_size must be positive (H, W), got {image_size}")
    if int(cam.height[0]) == H and int(cam.width[0]) == W:
        return cam
    sx, sy = W / float(cam.width[0]), H / float(cam.height[0])
    K = cam.K.clone()
    K[:, 0, 0] *= sx
    K[:, 0, 1] *= sx
    K[:, 0, 2] = (K[:, 0, 2] + 0.5) * sx - 0.5
    K[:, 1, 1] *= sy
    K[:, 1, 2] = (K[:, 1, 2] + 0.5) * sy - 0.5
    w = torch.full_like(cam.width, W)
    h = torch.full_like(cam.height, H)
    return CameraBatch(K, cam.R, cam.t, w, h)


def _project(verts: torch.Tensor, cam: CameraBatch) -> tuple[torch.Tensor, torch.Tensor]:
    c = cam.to(dtype=verts.dtype) if cam.K.dtype != verts.dtype else cam
    uv, z = c.project(verts)
    return uv[0], z[0]


def _check(verts: torch.Tensor, faces: torch.Tensor, cam: CameraBatch, name: str) -> None:
    if verts.dim() != 2 or verts.shape[-1] != 3:
        raise ValueError(f"{name}: verts must be (V, 3), got {tuple(verts.shape)}")
    if faces.dim() != 2 or faces.shape[-1] != 3 or faces.dtype not in (torch.int64, torch.int32):
        raise ValueError(f"{name}: faces must be (F, 3) integer indices, got {tuple(faces.shape)} {faces.dtype}")
    if faces.numel() and (int(faces.min()) < 0 or int(faces.max()) >= verts.shape[0]):
        raise ValueError(f"{name}: face indices out of range [0, {verts.shape[0]})")
    if len(cam) != 1:
        raise ValueError(f"{name}: expected a CameraBatch with one view, got {len(cam)}")


def _face_features(features: torch.Tensor | None, n_faces: int, n_verts: int,
                   features_on: Literal["auto", "face", "vertex"], name: str,
                   feature_index: torch.Tensor | None = None) -> tuple[torch.Tensor | None, str]:
    if features is None:
        return None, "face"
    if features.dim() != 2:
        raise ValueError(f"{name}: features must be (F, C) or (V, C), got {tuple(features.shape)}")
    if feature_index is not None:
        n_rows = {"face": n_faces, "vertex": n_verts}.get(features_on)
        if n_rows is None:
            raise ValueError(f"{name}: feature_index needs features_on='face' or 'vertex'")
        if feature_index.shape != (n_rows,):
            raise ValueError(f"{name}: feature_index must be ({n_rows},) for features_on={features_on!r}, "
                             f"got {tuple(feature_index.shape)}")
        if n_rows and (int(feature_index.min()) < 0 or int(feature_index.max()) >= features.shape[0]):
            raise ValueError(f"{name}: feature_index out of range [0, {features.shape[0]})")
        return features, features_on
    n = features.shape[0]
    if features_on == "auto":
        if n == n_faces == n_verts:
            raise ValueError(f"{name}: {n} features match both F and V; pass features_on='face' or 'vertex'")
        features_on = "face" if n == n_faces else "vertex" if n == n_verts else "bad"
    if features_on == "bad" or (features_on == "face" and n != n_faces) or (features_on == "vertex" and n != n_verts):
        raise ValueError(f"{name}: features have {n} rows; expected F={n_faces} (per face) or V={n_verts} (per vertex)")
    return features, features_on


def _slot_features(feats, on, f, fv, bw, feature_index):
    """(M, C) features of the M slots: the face's row, or the barycentric mix of its vertices' rows."""
    if on == "vertex":
        rows = fv.reshape(-1) if feature_index is None else feature_index.index_select(0, fv.reshape(-1))
        return (bw.unsqueeze(-1) * feats.index_select(0, rows).view(fv.shape[0], 3, -1)).sum(1)
    return feats.index_select(0, f if feature_index is None else feature_index.index_select(0, f))


def occluder_depth_map(occluder_verts: torch.Tensor, occluder_faces: torch.Tensor, cam: CameraBatch,
                       image_size: tuple[int, int], max_pairs: int = 1 << 20) -> torch.Tensor:
    """(H, W) depth of an opaque mesh at every pixel centre (hard, no gradient), +inf where it
    does not cover."""
    H, W = int(image_size[0]), int(image_size[1])
    cam = camera_for_size(cam, (H, W))
    _check(occluder_verts, occluder_faces, cam, "occluder")
    with torch.no_grad():
        uv, z = _project(occluder_verts.detach(), cam)
        _, zb = select_k_nearest(uv, z, occluder_faces.long(), H, W, 1, 0.0, clip_barycentric=False,
                                 max_pairs=max_pairs)
    return zb[:, 0].view(H, W)


def _occluder(verts: torch.Tensor | None, faces: torch.Tensor | None, depth: torch.Tensor | None, cam: CameraBatch,
              size: tuple[int, int], max_pairs: int, name: str) -> torch.Tensor | None:
    """The (H, W) occluder depth of a raster call: ``depth`` as given, or the mesh's depth map, or None."""
    if depth is not None:
        if verts is not None or faces is not None:
            raise ValueError(f"{name}: pass occluder_depth or occluder_verts / occluder_faces, not both")
        if tuple(depth.shape) != tuple(size):
            raise ValueError(f"{name}: occluder_depth must be {tuple(size)}, got {tuple(depth.shape)}")
        return depth
    if verts is None and faces is None:
        return None
    if verts is None or faces is None:
        raise ValueError(f"{name}: pass both occluder_verts and occluder_faces")
    return occluder_depth_map(verts, faces, cam, size, max_pairs)


def _gather_pairs(verts, faces, cam, H, W, face_idx, perspective_correct, clip, inside_edges=None,
                  compiled=False):
    """Differentiable per-(pixel, slot) geometry for the valid slots of ``face_idx`` (HW, K):
    flat slot index, face, face vertices, signed squared distance (px^2), depth, barycentrics.

    A (D, U) table of (u, v, z) of the vertices and outline edge ends is built for the U faces that
    occupy a slot, then read per slot with ``index_select`` (whose backward is a plain index_add,
    unlike advanced indexing's sorting index_put)."""
    uv, z = _project(verts, cam)
    valid = face_idx >= 0
    flat = valid.view(-1).nonzero().squeeze(1)
    f = face_idx.view(-1).index_select(0, flat)
    pix = torch.div(flat, face_idx.shape[1], rounding_mode="floor")
    px = (pix % W).to(verts.dtype)
    py = torch.div(pix, W, rounding_mode="floor").to(verts.dtype)
    used = torch.zeros(faces.shape[0], dtype=torch.bool, device=faces.device)
    used[f] = True
    uf = used.nonzero().squeeze(1)  # (U,) faces in a slot, ascending
    local = torch.empty(faces.shape[0], dtype=torch.int64, device=faces.device)
    local[uf] = torch.arange(uf.numel(), device=faces.device)
    vids = faces.index_select(0, uf)  # (U, 3)
    if inside_edges is not None:
        vids = torch.cat([vids, inside_edges.index_select(0, uf).flatten(1)], 1)  # (U, 3 + 2E)
    n = vids.shape[1]
    uvz = torch.cat([uv, z[:, None]], 1).T.contiguous()  # (3, V)
    table = uvz.index_select(1, vids.T.reshape(-1)).view(3 * n, uf.numel())  # rows: u_0..u_n-1, v_..., z_...
    rows = table.index_select(1, local.index_select(0, f))  # (3n, M)
    n_edges = 0 if inside_edges is None else inside_edges.shape[1]
    d_signed, zp, bw = _geometry_fn(compiled)(px, py, rows, n_edges, perspective_correct, clip)
    return flat, f, faces.index_select(0, f), d_signed, zp, bw


def slot_geometry(px: torch.Tensor, py: torch.Tensor, rows: torch.Tensor, n_edges: int, perspective_correct: bool,
                  clip: bool) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per slot: signed squared distance (px^2, negative inside), depth and barycentrics (M, 3).

    rows: (3n, M) with n = 3 + 2 n_edges: u of the 3 vertices then of the edge ends, then v, then z.
    Inside a face the distance is to its ``n_edges`` outline edges when given, else to its own edges."""
    n = 3 + 2 * n_edges
    u_rows, v_rows, z_rows = rows[:n], rows[n:2 * n], rows[2 * n:3 * n]
    vx, vy, vz = (u_rows[0], u_rows[1], u_rows[2]), (v_rows[0], v_rows[1], v_rows[2]), (z_rows[0], z_rows[1], z_rows[2])
    b = barycentric(px, py, vx, vy)
    inside = (b[0] > 0) & (b[1] > 0) & (b[2] > 0)
    d2 = point_triangle_dist2(px, py, vx, vy)
    if n_edges:  # inside: distance to the primitive's outline, not the triangle's
        d_in = None
        for e in range(n_edges):
            d = point_segment_dist2(px, py, u_rows[3 + 2 * e], v_rows[3 + 2 * e], u_rows[4 + 2 * e], v_rows[4 + 2 * e])
            d_in = d if d_in is None else torch.minimum(d_in, d)
        d2 = torch.where(inside, d_in, d2)
    zp, bw = interpolate_depth(b, vz, perspective_correct, clip)
    return torch.where(inside, -d2, d2), zp, torch.stack(bw, -1)


_COMPILED: dict[str, object] = {}


def _geometry_fn(compiled: bool):
    """:func:`slot_geometry`, eager or through ``torch.compile(dynamic=True)`` (one fused kernel
    forward and backward: about 5x faster on CPU, after a compile of about a minute, longer on a
    loaded machine; the inductor cache keeps it across runs)."""
    if not compiled:
        return slot_geometry
    if "geometry" not in _COMPILED:
        _COMPILED["geometry"] = torch.compile(slot_geometry, dynamic=True)
    return _COMPILED["geometry"]


def _dense(flat: torch.Tensor, values: torch.Tensor, n: int, fill: float) -> torch.Tensor:
    out = values.new_full((n,) + tuple(values.shape[1:]), fill)
    return out.index_put((flat,), values)


def soft_rasterize(verts_world: torch.Tensor, faces: torch.Tensor, cam: CameraBatch, image_size: tuple[int, int], *,
                   faces_per_pixel: int = 16, blur_radius: float = 1e-4, sigma: float = 1e-5, gamma: float = 1e-5,
                   features: torch.Tensor | None = None, features_on: Literal["auto", "face", "vertex"] = "auto",
                   occluder_verts: torch.Tensor | None = None, occluder_faces: torch.Tensor | None = None,
                   occluder_depth: torch.Tensor | None = None,
                   background: torch.Tensor | None = None, znear: float = 0.1, zfar: float = 10.0,
                   perspective_correct: bool = False, inside_edges: torch.Tensor | None = None,
                   feature_index: torch.Tensor | None = None, max_pairs: int = 1 << 20,
                   compiled: bool = False) -> RasterOutput:
    """Soft-rasterise a triangle mesh seen by one camera (PyTorch3D semantics, module docstring).

    Args:
        verts_world: (V, 3) vertices, world frame, scene units; gradients flow to them.
        faces: (F, 3) int64 vertex indices.
        cam: CameraBatch of one view (OpenCV); rescaled to ``image_size`` if its size differs.
        image_size: (H, W) pixels.
        faces_per_pixel: K.
        blur_radius: squared NDC distance within which a face outside a pixel still counts.
        sigma: sharpness of p = sigmoid(-d / sigma), squared NDC units.
        gamma: depth softmax temperature on z_inv (unitless).
        features: (F, C) per-face or (V, C) per-vertex features (barycentric interpolation);
            ``features_on`` disambiguates when F == V. None: C = 0.
        feature_index: optional (F,) or (V,) int64 row of ``features`` for each face (features_on=
            'face') or vertex ('vertex'), e.g. the strand of each face: ``features`` is then any
            (R, C) table and no (F, C) copy is made.
        occluder_verts, occluder_faces: optional opaque mesh (world frame) that hides faces behind it.
        occluder_depth: instead of the mesh, its :func:`occluder_depth_map` for this camera and size,
            (H, W): a mesh and views that do not change need it once per view, not once per call.
        background: (C,) feature of the background (zeros by default).
        znear, zfar: depth range of z_inv, scene units (official: 0.1, 10).
        perspective_correct: perspective-correct barycentrics (off in the official rasteriser).
        inside_edges: optional (F, E, 2) vertex-index pairs; a pixel inside a face then measures
            its (negative) distance to these edges instead of the triangle's own edges, e.g. the
            ribbon outline of :func:`hairlib.render.quads.strand_inside_edges` (no seam along the
            quad diagonals and segment joints). Selection and outside distances are unchanged.
        max_pairs: memory bound of the selection, in (face, pixel) candidate pairs per chunk.
        compiled: run the per-slot geometry through ``torch.compile`` (see :func:`_geometry_fn`).
    Returns:
        RasterOutput (see its docstring).
    """
    H, W = int(image_size[0]), int(image_size[1])
    cam = camera_for_size(cam, (H, W))
    _check(verts_world, faces, cam, "soft_rasterize")
    if faces_per_pixel < 1 or blur_radius < 0 or sigma <= 0 or gamma <= 0 or not zfar > znear:
        raise ValueError(f"soft_rasterize: bad settings faces_per_pixel={faces_per_pixel}, blur_radius={blur_radius}, "
                         f"sigma={sigma}, gamma={gamma}, znear={znear}, zfar={zfar}")
    faces = faces.long()
    feats, on = _face_features(features, faces.shape[0], verts_world.shape[0], features_on, "soft_rasterize",
                               feature_index)
    C = 0 if feats is None else feats.shape[1]
    ndc_per_px = 2.0 / min(H, W)
    occ = _occluder(occluder_verts, occluder_faces, occluder_depth, cam, (H, W), max_pairs, "soft_rasterize")
    K, HW = faces_per_pixel, H * W
    with torch.no_grad():
        uv0, z0 = _project(verts_world.detach(), cam)
        face_idx, _ = select_k_nearest(uv0, z0, faces, H, W, K, blur_radius / ndc_per_px ** 2,
                                       perspective_correct=perspective_correct, clip_barycentric=blur_radius > 0,
                                       depth_limit=None if occ is None else occ.view(-1), max_pairs=max_pairs)
    if inside_edges is not None and (inside_edges.dim() != 3 or inside_edges.shape[0] != faces.shape[0]
                                     or inside_edges.shape[2] != 2):
        raise ValueError(f"soft_rasterize: inside_edges must be (F={faces.shape[0]}, E, 2), got "
                         f"{tuple(inside_edges.shape)}")
    flat, f, fv, d_px, zp, bw = _gather_pairs(verts_world, faces, cam, H, W, face_idx, perspective_correct,
                                              blur_radius > 0, None if inside_edges is None else inside_edges.long(),
                                              compiled)
    d = d_px * ndc_per_px ** 2  # squared NDC distance, negative inside
    p = torch.sigmoid(-d / sigma)
    n = HW * K
    probs = _dense(flat, p, n, 0.0).view(HW, K)
    zbuf = _dense(flat, zp, n, -1.0).view(HW, K)
    valid = face_idx >= 0
    # softmax_rgb_blend (PyTorch3D), the K axis last
    alpha = torch.prod(1.0 - probs, dim=-1)
    z_inv = (zfar - zbuf) / (zfar - znear) * valid
    z_inv_max = z_inv.amax(-1, keepdim=True).clamp(min=BLEND_EPS)
    w = probs * torch.exp((z_inv - z_inv_max) / gamma)
    delta = torch.exp((BLEND_EPS - z_inv_max) / gamma).clamp(min=BLEND_EPS)
    denom = w.sum(-1, keepdim=True) + delta  # (HW, 1)
    if C:
        bg = (torch.zeros(C, dtype=feats.dtype, device=feats.device) if background is None
              else torch.as_tensor(background, dtype=feats.dtype, device=feats.device).reshape(C))
        c = _slot_features(feats, on, f, fv, bw, feature_index)  # (M, C)
        wc = w.view(-1)[flat].unsqueeze(-1) * c
        num = torch.zeros(HW, C, dtype=wc.dtype, device=wc.device).index_add(
            0, torch.div(flat, K, rounding_mode="floor"), wc)
        out_feat = (num + delta * bg) / denom
    else:
        out_feat = verts_world.new_zeros(HW, 0)
    depth = torch.where(valid[:, 0], zbuf[:, 0], torch.full_like(zbuf[:, 0], -1.0))
    return RasterOutput(
        features=out_feat.view(H, W, C), silhouette=(1.0 - alpha).view(H, W), depth=depth.view(H, W),
        face_idx=face_idx.view(H, W, K), dists=_dense(flat, d, n, 0.0).view(H, W, K), zbuf=zbuf.view(H, W, K),
        bary=_dense(flat, bw, n, 0.0).view(H, W, K, 3), probs=probs.view(H, W, K), occluder_depth=occ)


def hard_rasterize(verts_world: torch.Tensor, faces: torch.Tensor, cam: CameraBatch, image_size: tuple[int, int], *,
                   features: torch.Tensor | None = None, features_on: Literal["auto", "face", "vertex"] = "auto",
                   occluder_verts: torch.Tensor | None = None, occluder_faces: torch.Tensor | None = None,
                   occluder_depth: torch.Tensor | None = None,
                   background: torch.Tensor | None = None, perspective_correct: bool = False,
                   feature_index: torch.Tensor | None = None, max_pairs: int = 1 << 20) -> RasterOutput:
    """Hard z-buffer rasterisation (K = 1, no blur): per pixel the nearest face containing its
    centre. ``features`` (H, W, C) are that face's features (barycentric interpolation of
    per-vertex ones), differentiable in the features and, through the barycentrics, in the
    vertices; ``silhouette`` is the 0/1 coverage. Arguments as :func:`soft_rasterize`."""
    H, W = int(image_size[0]), int(image_size[1])
    cam = camera_for_size(cam, (H, W))
    _check(verts_world, faces, cam, "hard_rasterize")
    faces = faces.long()
    feats, on = _face_features(features, faces.shape[0], verts_world.shape[0], features_on, "hard_rasterize",
                               feature_index)
    C = 0 if feats is None else feats.shape[1]
    occ = _occluder(occluder_verts, occluder_faces, occluder_depth, cam, (H, W), max_pairs, "hard_rasterize")
    HW = H * W
    with torch.no_grad():
        uv0, z0 = _project(verts_world.detach(), cam)
        face_idx, _ = select_k_nearest(uv0, z0, faces, H, W, 1, 0.0, perspective_correct=perspective_correct,
                                       clip_barycentric=False, depth_limit=None if occ is None else occ.view(-1),
                                       max_pairs=max_pairs)
    flat, f, fv, d_px, zp, bw = _gather_pairs(verts_world, faces, cam, H, W, face_idx, perspective_correct, False)
    valid = face_idx[:, 0] >= 0
    if C:
        bg = (torch.zeros(C, dtype=feats.dtype, device=feats.device) if background is None
              else torch.as_tensor(background, dtype=feats.dtype, device=feats.device).reshape(C))
        c = _slot_features(feats, on, f, fv, bw, feature_index)
        out_feat = bg.expand(HW, C).contiguous().index_put((flat,), c)
    else:
        out_feat = verts_world.new_zeros(HW, 0)
    ndc2 = (2.0 / min(H, W)) ** 2
    return RasterOutput(
        features=out_feat.view(H, W, C), silhouette=valid.to(verts_world.dtype).view(H, W),
        depth=_dense(flat, zp, HW, -1.0).view(H, W), face_idx=face_idx.view(H, W, 1),
        dists=_dense(flat, d_px * ndc2, HW, 0.0).view(H, W, 1), zbuf=_dense(flat, zp, HW, -1.0).view(H, W, 1),
        bary=_dense(flat, bw, HW, 0.0).view(H, W, 1, 3), probs=valid.to(verts_world.dtype).view(H, W, 1),
        occluder_depth=occ)
