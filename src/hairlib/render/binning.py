"""Choosing the K nearest faces of every pixel, without gradients, in bounded memory.

The rasteriser's discrete half (PyTorch3D's ``rasterize_meshes`` selection): for every pixel, the
K faces with the smallest depth among those that contain the pixel centre or lie within the blur
radius of it. Faces are binned to the pixels of their bounding boxes grown by the blur radius (bins
of one pixel: the (face, pixel) candidate pairs are enumerated in one vectorised step per chunk).
Strand segments cover a few pixels each, so this enumerates far fewer pairs than tiles x faces.

Memory stays bounded: faces are sorted by their nearest depth and processed in chunks of at most
``max_pairs`` candidate pairs; no (H * W * F) tensor ever exists. A pixel whose K-th candidate is
nearer than every face still to come is finished, and later chunks skip it (a summed-area table of
finished pixels drops whole faces whose box is finished; the rest are dropped per pair), which keeps
the work close to K candidates per pixel on deep hair. Ties in depth are broken arbitrarily.

Units: pixels (u column, v row, centres at integers, OpenCV); depth z in scene units along the
optical axis. ``blur_px2`` is the blur radius as a squared distance in pixels.
"""

from __future__ import annotations

import math

import torch

Z_MIN = 1e-6  # faces with a vertex at depth <= Z_MIN (behind or on the camera plane) are culled
AREA_MIN = 1e-6  # faces with |screen area| below this (px^2, twice the area) are degenerate: not rasterised
# (their barycentrics, and gradients, would blow up; a ribbon seen end-on)
_ZBITS = 31
_DEBUG = False


def point_segment_dist2(px, py, ax, ay, bx, by):
    """Squared distance from points (px, py) to segments a-b (all (P,) tensors)."""
    ex, ey = bx - ax, by - ay
    qx, qy = px - ax, py - ay
    t = ((qx * ex + qy * ey) / (ex * ex + ey * ey).clamp(min=1e-20)).clamp(0.0, 1.0)
    dx, dy = qx - t * ex, qy - t * ey
    return dx * dx + dy * dy


def point_triangle_dist2(px, py, vx, vy):
    """Squared distance from points (px, py) (P,) to the boundary of triangles with vertices
    vx, vy (3 tensors of (P,) each): min over the three edges of the point-segment distance."""
    best = None
    for a, b in ((0, 1), (1, 2), (2, 0)):
        d = point_segment_dist2(px, py, vx[a], vy[a], vx[b], vy[b])
        best = d if best is None else torch.minimum(best, d)
    return best


def barycentric(px, py, vx, vy):
    """Screen-space barycentric coordinates (3 tensors) of points in triangles (PyTorch3D's edge
    functions; sum to 1; all > 0 inside)."""
    area = (vx[1] - vx[0]) * (vy[2] - vy[0]) - (vy[1] - vy[0]) * (vx[2] - vx[0])
    w0 = (vx[1] - px) * (vy[2] - py) - (vy[1] - py) * (vx[2] - px)
    w1 = (vx[2] - px) * (vy[0] - py) - (vy[2] - py) * (vx[0] - px)
    w2 = (vx[0] - px) * (vy[1] - py) - (vy[0] - py) * (vx[1] - px)
    return w0 / area, w1 / area, w2 / area


def interpolate_depth(b, vz, perspective_correct: bool, clip: bool):
    """Barycentrics b (3 tensors) -> (depth, weights used). Perspective correction first, then
    clipping to the face (negative weights set to 0 and renormalised), as PyTorch3D does."""
    if perspective_correct:
        q = [b[i] / vz[i] for i in range(3)]
        s = q[0] + q[1] + q[2]
        b = [qi / s for qi in q]
    if clip:
        c = [bi.clamp(min=0.0) for bi in b]
        s = (c[0] + c[1] + c[2]).clamp(min=1e-12)
        b = [ci / s for ci in c]
    return b[0] * vz[0] + b[1] * vz[1] + b[2] * vz[2], b


@torch.no_grad()
def select_k_nearest(uv: torch.Tensor, z: torch.Tensor, faces: torch.Tensor, height: int, width: int,
                     k: int, blur_px2: float, *, perspective_correct: bool = False,
                     clip_barycentric: bool | None = None, depth_limit: torch.Tensor | None = None,
                     max_pairs: int = 1 << 20, target_chunks: int = 8) -> tuple[torch.Tensor, torch.Tensor]:
    """The K nearest faces of every pixel (no gradients).

    Args:
        uv: (V, 2) screen positions of the vertices, pixels; z: (V,) their depths, scene units.
        faces: (F, 3) int64 vertex indices.
        height, width: image size in pixels.
        k: faces kept per pixel.
        blur_px2: squared blur radius in pixels^2 (0: only faces that contain the pixel centre,
            edges included).
        perspective_correct, clip_barycentric: how the depth at the pixel is interpolated
            (clip defaults to ``blur_px2 > 0`` as in PyTorch3D).
        depth_limit: optional (H * W,) depths; candidates at or beyond it are dropped (an opaque
            occluder already rasterised), +inf where nothing occludes.
        max_pairs: most (face, pixel) candidate pairs held at once (memory bound).
        target_chunks: split the faces into at least this many depth-ordered chunks, so that
            finished pixels can be skipped.
    Returns:
        face_idx: (H * W, k) int64 face indices sorted by increasing depth, -1 where empty;
        zbuf: (H * W, k) their depths at the pixel (no gradient), +inf where empty.
    """
    if clip_barycentric is None:
        clip_barycentric = blur_px2 > 0
    dev, dt = uv.device, uv.dtype
    HW = height * width
    face_out = torch.full((HW, k), -1, dtype=torch.int64, device=dev)
    z_out = torch.full((HW, k), math.inf, dtype=dt, device=dev)
    if faces.numel() == 0:
        return face_out, z_out
    # (9, F) table: u0 u1 u2 v0 v1 v2 z0 z1 z2 of every face (one gather of the vertex arrays)
    tab = torch.cat([uv.T.contiguous()[:, faces.T].reshape(6, -1), z[None, faces.T].reshape(3, -1)], 0)
    u, v, zz = tab[0:3], tab[3:6], tab[6:9]
    radius = math.sqrt(max(blur_px2, 0.0))
    lo_u, hi_u = torch.minimum(torch.minimum(u[0], u[1]), u[2]), torch.maximum(torch.maximum(u[0], u[1]), u[2])
    lo_v, hi_v = torch.minimum(torch.minimum(v[0], v[1]), v[2]), torch.maximum(torch.maximum(v[0], v[1]), v[2])
    x0 = torch.ceil(lo_u - radius).clamp(min=0)
    y0 = torch.ceil(lo_v - radius).clamp(min=0)
    nx = (torch.floor(hi_u + radius).clamp(max=width - 1) - x0 + 1).clamp(min=0)
    ny = (torch.floor(hi_v + radius).clamp(max=height - 1) - y0 + 1).clamp(min=0)
    area2 = (u[1] - u[0]) * (v[2] - v[0]) - (v[1] - v[0]) * (u[2] - u[0])
    fzmin = torch.minimum(torch.minimum(zz[0], zz[1]), zz[2])
    ok = ((fzmin > Z_MIN) & torch.isfinite(tab).all(0) & (area2.abs() > AREA_MIN) & (nx > 0) & (ny > 0))
    fid = ok.nonzero().squeeze(1)
    if fid.numel() == 0:
        return face_out, z_out
    zmin = fzmin[fid]
    order = torch.argsort(zmin)
    fid, zmin = fid[order], zmin[order]
    n_pairs = (nx[fid] * ny[fid]).long()
    total = int(n_pairs.sum())
    budget = max(min(max_pairs, -(-total // target_chunks)), int(n_pairs.max()))
    csum = torch.cumsum(n_pairs, 0)
    bounds = torch.searchsorted(csum, torch.arange(budget, total + budget, budget, device=dev), right=True)
    starts = [0] + [int(b) for b in bounds.tolist()]
    starts = sorted(set(s for s in starts if s <= fid.numel()))
    if starts[-1] != fid.numel():
        starts.append(fid.numel())

    # Per-face rows carried to the pairs: vertex screen coords, depths, box origin and width.
    zq_lo = float(zmin[0])
    zq_hi = float(zz[:, fid].max())
    zq_scale = ((1 << _ZBITS) - 1) / max(zq_hi - zq_lo, 1e-12)
    done = torch.zeros(HW, dtype=torch.bool, device=dev)
    kept_pix, kept_z, kept_f = [], [], []
    cnt = torch.zeros(HW, dtype=torch.int64, device=dev)  # candidates nearer than the next chunk's faces
    pend_pix = torch.zeros(0, dtype=torch.int64, device=dev)  # candidates not counted yet (deeper)
    pend_z = torch.zeros(0, dtype=dt, device=dev)
    for c in range(len(starts) - 1):
        s, e = starts[c], starts[c + 1]
        if s >= e:
            continue
        f = fid[s:e]
        cx0, cy0, cnx, cny = x0[f], y0[f], nx[f], ny[f]
        if c > 0 and bool(done.any()):
            sat = torch.nn.functional.pad(done.view(height, width).to(torch.int32).cumsum(0).cumsum(1), (1, 0, 1, 0))
            xa, ya = cx0.long(), cy0.long()
            xb, yb = xa + cnx.long(), ya + cny.long()
            n_done = sat[yb, xb] - sat[ya, xb] - sat[yb, xa] + sat[ya, xa]
            live = n_done < (cnx * cny).long()
            f, cx0, cy0, cnx, cny = f[live], cx0[live], cy0[live], cnx[live], cny[live]
            if f.numel() == 0:
                continue
        counts = (cnx * cny).long()
        rows = torch.cat([torch.stack([cx0, cy0, cnx]), tab.index_select(1, f)], 0)
        first = torch.cumsum(counts, 0) - counts
        rows = torch.cat([rows, first.to(dt)[None]], 0)
        rep = torch.repeat_interleave(rows, counts, dim=1)  # (13, P)
        pf = torch.repeat_interleave(f, counts)
        P = rep.shape[1]
        local = torch.arange(P, device=dev, dtype=dt) - rep[12]
        dy = torch.floor((local + 0.5) / rep[2])
        px = rep[0] + (local - dy * rep[2])
        py = rep[1] + dy
        pix = (py * width + px).long()
        sel = ~done[pix] if c > 0 else torch.ones_like(pix, dtype=torch.bool)
        vx, vy, vz = (rep[3], rep[4], rep[5]), (rep[6], rep[7], rep[8]), (rep[9], rep[10], rep[11])
        b = barycentric(px, py, vx, vy)
        inside = (b[0] > 0) & (b[1] > 0) & (b[2] > 0)
        if blur_px2 > 0:
            near = point_triangle_dist2(px, py, vx, vy) < blur_px2
            sel &= inside | near
        else:  # hard: a centre on an edge counts (closed triangles), so shared edges leave no crack
            sel &= (b[0] >= 0) & (b[1] >= 0) & (b[2] >= 0)
        zp, _ = interpolate_depth(b, vz, perspective_correct, clip_barycentric)
        sel &= zp > 0
        if depth_limit is not None:
            sel &= zp < depth_limit[pix]
        idx = sel.nonzero().squeeze(1)
        if _DEBUG:
            print('chunk', c, 'faces', f.numel(), 'pairs', P, 'kept', idx.numel())
        kp, kz = pix.index_select(0, idx), zp.index_select(0, idx)
        kept_pix.append(kp)
        kept_z.append(kz)
        kept_f.append(pf.index_select(0, idx))
        if c + 2 < len(starts):  # finished: k candidates nearer than every face still to come
            z_next = zmin[starts[c + 1]]
            kp, kz = torch.cat([pend_pix, kp]), torch.cat([pend_z, kz])
            near = kz <= z_next
            cnt += torch.bincount(kp[near], minlength=HW)
            pend_pix, pend_z = kp[~near], kz[~near]
            done = cnt >= k

    pix, zc, fc = torch.cat(kept_pix), torch.cat(kept_z), torch.cat(kept_f)
    if pix.numel() == 0:
        return face_out, z_out
    zq = ((zc.double() - zq_lo) * zq_scale).clamp(0, (1 << _ZBITS) - 1).long().clamp(0, (1 << _ZBITS) - 1)
    key, perm = torch.sort((pix << _ZBITS) | zq)
    pix_s = key >> _ZBITS
    n = pix_s.numel()
    ar = torch.arange(n, device=dev)
    is_start = torch.ones(n, dtype=torch.bool, device=dev)
    is_start[1:] = pix_s[1:] != pix_s[:-1]
    start = torch.cummax(torch.where(is_start, ar, torch.zeros_like(ar)), 0).values
    rank = ar - start
    keep = rank < k
    pix_s, rank, perm = pix_s[keep], rank[keep], perm[keep]
    face_out[pix_s, rank] = fc[perm]
    z_out[pix_s, rank] = zc[perm]
    return face_out, z_out
