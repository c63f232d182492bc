"""Soft / hard rasteriser (hairlib.render.raster, .binning): gradients, K-nearest selection,
occlusion, memory bound. Tiny synthetic scenes built here."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import pytest
import torch

from hairlib.geometry.cameras import CameraBatch
from hairlib.render.binning import barycentric, point_triangle_dist2, select_k_nearest
from hairlib.render.raster import camera_for_size, hard_rasterize, soft_rasterize


def pinhole(H: int, W: int, f: float, dtype=torch.float64) -> CameraBatch:
    """Camera at the origin looking down +z (OpenCV), principal point at the image centre."""
    K = torch.tensor([[[f, 0.0, (W - 1) / 2], [0.0, f, (H - 1) / 2], [0.0, 0.0, 1.0]]], dtype=dtype)
    return CameraBatch(K, torch.eye(3, dtype=dtype)[None], torch.zeros(1, 3, dtype=dtype),
                       torch.tensor([W]), torch.tensor([H]))


def square(cx: float, cy: float, half: float, z: float, dtype=torch.float64):
    """Two triangles of an axis-aligned square in the plane at depth z (world = camera frame)."""
    v = torch.tensor([[cx - half, cy - half, z], [cx + half, cy - half, z], [cx + half, cy + half, z],
                      [cx - half, cy + half, z]], dtype=dtype)
    return v, torch.tensor([[0, 1, 2], [0, 2, 3]])


def test_gradcheck_soft_rasterize_float64():
    torch.manual_seed(0)
    cam = pinhole(10, 12, 12.0)
    verts = torch.tensor([[-0.31, -0.27, 1.0], [0.26, -0.21, 1.1], [0.043, 0.317, 0.9],
                          [-0.113, -0.047, 1.3], [0.413, 0.061, 1.2], [0.207, 0.353, 1.25]], dtype=torch.float64)
    faces = torch.tensor([[0, 1, 2], [3, 4, 5]])  # no pixel centre on an edge (kinks of min / clamp)
    feats = torch.rand(6, 2, dtype=torch.float64)
    # smooth settings so that finite differences resolve the sigmoid and the depth softmax; the blur
    # radius cuts p at sigmoid(-40), so that a face entering the radius makes no visible jump
    kw = dict(faces_per_pixel=2, blur_radius=0.2, sigma=5e-3, gamma=0.05, znear=0.5, zfar=2.0,
              background=torch.tensor([0.2, 0.7], dtype=torch.float64))

    def fn(v, c):
        out = soft_rasterize(v, faces, cam, (10, 12), features=c, features_on="vertex", **kw)
        return out.silhouette, out.features

    assert torch.autograd.gradcheck(fn, (verts.clone().requires_grad_(), feats.clone().requires_grad_()),
                                    eps=1e-6, atol=1e-5, rtol=1e-3)


def test_gradcheck_outline_edges_and_perspective():
    cam = pinhole(8, 8, 10.0)
    verts = torch.tensor([[-0.313, -0.107, 1.0], [-0.291, 0.113, 1.0], [0.317, -0.093, 1.2], [0.296, 0.121, 1.2]],
                         dtype=torch.float64)
    faces = torch.tensor([[0, 1, 3], [0, 3, 2]])
    edges = torch.tensor([[[0, 2], [1, 3], [0, 1], [2, 3]]] * 2)
    feats = torch.rand(2, 1, dtype=torch.float64)

    def fn(v):
        out = soft_rasterize(v, faces, cam, (8, 8), faces_per_pixel=2, blur_radius=0.4, sigma=1e-2, gamma=0.1,
                             znear=0.5, zfar=2.0, features=feats, features_on="face", inside_edges=edges,
                             perspective_correct=True)
        return out.silhouette, out.features

    assert torch.autograd.gradcheck(fn, (verts.clone().requires_grad_(),), eps=1e-6, atol=1e-5, rtol=1e-3)


def test_softmax_blend_matches_formula():
    """Two overlapping squares: the pixel's colour is PyTorch3D's softmax_rgb_blend of its K entries."""
    cam = pinhole(16, 16, 16.0)
    v1, f1 = square(0.0, 0.0, 0.4, 1.0)
    v2, f2 = square(0.1, 0.0, 0.4, 1.001)  # 1 mm behind: weight exp(-0.001 / 9.9 / gamma) ~ 4e-5
    verts = torch.cat([v1, v2])
    faces = torch.cat([f1, f2 + 4])
    feats = torch.tensor([[1.0], [1.0], [0.0], [0.0]], dtype=torch.float64)
    bg = torch.tensor([0.5], dtype=torch.float64)
    sigma, gamma, znear, zfar = 1e-3, 1e-5, 0.1, 10.0
    out = soft_rasterize(verts, faces, cam, (16, 16), faces_per_pixel=4, blur_radius=1e-2, sigma=sigma, gamma=gamma,
                         features=feats, features_on="face", background=bg, znear=znear, zfar=zfar)
    y, x = 8, 10
    valid = out.face_idx[y, x] >= 0
    assert valid.sum() >= 2
    p = torch.sigmoid(-out.dists[y, x][valid] / sigma)
    assert torch.allclose(p, out.probs[y, x][valid])
    z_inv = (zfar - out.zbuf[y, x][valid]) / (zfar - znear)
    w = p * torch.exp((z_inv - z_inv.max()) / gamma)
    delta = max(math.exp((1e-10 - float(z_inv.max())) / gamma), 1e-10)
    c = feats[out.face_idx[y, x][valid], 0]
    expect = ((w * c).sum() + delta * bg[0]) / (w.sum() + delta)
    assert torch.allclose(out.features[y, x, 0], expect)
    assert torch.allclose(out.silhouette[y, x], 1 - torch.prod(1 - p))
    # the nearer square (depth 1.0, colour 1) wins where both cover the pixel
    assert float(out.features[y, x, 0]) > 0.99
    # background where nothing is near
    assert torch.allclose(out.features[0, 0], bg) and float(out.silhouette[0, 0]) == 0.0


def _brute_force_knn(uv, z, faces, H, W, K, blur_px2):
    """Dense (H, W, F) reference of the K nearest faces (tiny scenes only)."""
    v, u = torch.meshgrid(torch.arange(H, dtype=uv.dtype), torch.arange(W, dtype=uv.dtype), indexing="ij")
    px, py = u.reshape(-1, 1), v.reshape(-1, 1)
    fu, fv, fz = uv[faces][..., 0], uv[faces][..., 1], z[faces]
    vx = tuple(fu[:, i][None] for i in range(3))
    vy = tuple(fv[:, i][None] for i in range(3))
    b = barycentric(px, py, vx, vy)
    inside = (b[0] > 0) & (b[1] > 0) & (b[2] > 0)
    d2 = point_triangle_dist2(px, py, vx, vy)
    c = [bi.clamp(min=0) for bi in b]
    s = c[0] + c[1] + c[2]
    zp = sum(c[i] / s * fz[:, i][None] for i in range(3))
    ok = inside | (d2 < blur_px2)
    zp = torch.where(ok, zp, torch.full_like(zp, math.inf))
    zs, idx = torch.sort(zp, dim=1)
    idx = torch.where(torch.isfinite(zs), idx, torch.full_like(idx, -1))
    return idx[:, :K], zs[:, :K]


@pytest.mark.parametrize("max_pairs,target_chunks", [(1 << 20, 1), (300, 8), (50, 64)])
def test_k_nearest_matches_brute_force(max_pairs, target_chunks):
    """Random triangle soup with distinct depths: the chunked, early-terminating selection picks
    exactly the brute-force K nearest per pixel, sorted by depth (several chunkings)."""
    g = torch.Generator().manual_seed(1)
    H, W, F, K = 20, 24, 60, 4
    uv = torch.rand(F * 3, 2, generator=g, dtype=torch.float64) * torch.tensor([W + 4.0, H + 4.0]) - 2
    uv = uv.view(F, 3, 2)
    uv = uv.mean(1, keepdim=True) + 0.35 * (uv - uv.mean(1, keepdim=True))  # smallish triangles
    z = (1.0 + torch.rand(F, 1, generator=g, dtype=torch.float64) + 0.01 * torch.rand(F, 3, generator=g,
                                                                                      dtype=torch.float64))
    uv, z = uv.reshape(-1, 2), z.reshape(-1)
    faces = torch.arange(F * 3).view(F, 3)
    blur = 1.5
    idx, zb = select_k_nearest(uv, z, faces, H, W, K, blur, max_pairs=max_pairs, target_chunks=target_chunks)
    ref_idx, ref_z = _brute_force_knn(uv, z, faces, H, W, K, blur)
    assert (ref_idx >= 0).sum() > 200  # the scene is dense enough to fill K at many pixels
    assert (ref_idx[:, -1] >= 0).sum() > 20
    assert torch.equal(idx, ref_idx)
    fin = torch.isfinite(ref_z)
    assert torch.allclose(zb[fin], ref_z[fin])
    assert bool((zb[:, 1:] >= zb[:, :-1]).all())


def test_depth_order_picks_nearest_of_stacked_squares():
    """Twelve squares covering the image at shuffled depths: K = 5 keeps the five nearest, in order."""
    cam = pinhole(8, 8, 8.0)
    depths = torch.tensor([3.0, 1.5, 2.5, 1.2, 4.0, 2.0, 1.8, 3.5, 1.1, 2.2, 3.2, 1.3], dtype=torch.float64)
    vs, fs = [], []
    for i, d in enumerate(depths):
        v, f = square(0.0, 0.0, 2.0 * float(d), float(d))
        vs.append(v)
        fs.append(f + 4 * i)
    out = soft_rasterize(torch.cat(vs), torch.cat(fs), cam, (8, 8), faces_per_pixel=5)
    zs = out.zbuf[4, 3]
    assert torch.allclose(zs, torch.sort(depths).values[:5])
    assert torch.allclose(out.depth, torch.full((8, 8), 1.1, dtype=torch.float64))


def test_occluder_hides_what_is_behind_it():
    cam = pinhole(32, 32, 32.0)
    hair_v, hair_f = square(0.013, 0.0, 0.3, 1.0)  # covers the centre; no pixel centre on its diagonal
    occ_front_v, occ_f = square(-0.3, 0.0, 0.3, 0.8)  # left half, in front
    occ_back_v, _ = square(-0.3, 0.0, 0.3, 1.5)  # left half, behind
    feats = torch.ones(2, 1, dtype=torch.float64)
    kw = dict(faces_per_pixel=4, blur_radius=1e-4, sigma=1e-5, features=feats, features_on="face")
    free = soft_rasterize(hair_v, hair_f, cam, (32, 32), **kw)
    front = soft_rasterize(hair_v, hair_f, cam, (32, 32), occluder_verts=occ_front_v, occluder_faces=occ_f, **kw)
    back = soft_rasterize(hair_v, hair_f, cam, (32, 32), occluder_verts=occ_back_v, occluder_faces=occ_f, **kw)
    left, right = (slice(12, 20), slice(8, 14)), (slice(12, 20), slice(18, 24))
    assert float(free.silhouette[left].min()) > 0.99 and float(free.silhouette[right].min()) > 0.99
    assert float(front.silhouette[left].max()) == 0.0  # hidden by the occluder
    assert float(front.silhouette[right].min()) > 0.99
    assert torch.isfinite(front.occluder_depth[left]).all() and torch.allclose(
        front.occluder_depth[left], torch.full_like(front.occluder_depth[left], 0.8))
    assert torch.equal(back.silhouette, free.silhouette)  # an occluder behind changes nothing
    hard = hard_rasterize(hair_v, hair_f, cam, (32, 32), occluder_verts=occ_front_v, occluder_faces=occ_f)
    assert float(hard.silhouette[left].max()) == 0.0 and float(hard.silhouette[right].min()) == 1.0


def test_hard_rasterize_interpolates_vertex_features():
    cam = pinhole(16, 16, 16.0)
    v, f = square(0.0, 0.0, 0.45, 1.0)
    feats = v[:, :1].clone()  # world x as a feature: linear across the square
    out = hard_rasterize(v, f, cam, (16, 16), features=feats, features_on="vertex")
    cov = out.silhouette > 0
    u = torch.arange(16, dtype=torch.float64)[None].expand(16, 16)
    x_world = (u - 7.5) / 16.0  # the pixel centre's ray hits z = 1 at this x
    assert int(cov.sum()) == 14 * 14
    assert torch.allclose(out.features[..., 0][cov], x_world[cov], atol=1e-9)
    assert torch.allclose(out.depth[cov], torch.ones_like(out.depth[cov]))
    assert float(out.depth[0, 0]) == -1.0


def test_camera_for_size_keeps_pixel_centres():
    cam = pinhole(100, 200, 150.0)
    X = torch.tensor([[0.1, -0.05, 1.0]], dtype=torch.float64)
    uv, _ = cam.project(X)
    half = camera_for_size(cam, (50, 100))
    uv2, _ = half.project(X)
    assert torch.allclose(uv2, (uv + 0.5) * 0.5 - 0.5)
    assert int(half.width[0]) == 100 and int(half.height[0]) == 50


def test_bad_inputs_raise():
    cam = pinhole(8, 8, 8.0)
    v, f = square(0.0, 0.0, 0.4, 1.0)
    with pytest.raises(ValueError, match="features"):
        soft_rasterize(v, f, cam, (8, 8), features=torch.ones(3, 1, dtype=torch.float64))
    with pytest.raises(ValueError, match="out of range"):
        soft_rasterize(v, f + 10, cam, (8, 8))
    with pytest.raises(ValueError, match="one view"):
        soft_rasterize(v, f, CameraBatch(*(torch.cat([x, x]) for x in (cam.K, cam.R, cam.t, cam.width, cam.height))),
                       (8, 8))
    with pytest.raises(ValueError, match="occluder"):
        soft_rasterize(v, f, cam, (8, 8), occluder_verts=v)


def test_memory_bounded_where_dense_would_be_huge():
    """1000 strands x 50 points (98k faces) at 384 x 384: a dense (H * W * F) float tensor would be
    58 GB; the rasteriser's forward + backward must stay under 1.5 GB of peak resident memory.
    Run in a fresh interpreter so that the peak belongs to this case alone."""
    code = textwrap.dedent("""
        import resource, torch
        torch.set_num_threads(1)
        from hairlib.geometry.cameras import CameraBatch
        from hairlib.render.strands import render_strands
        g = torch.Generator().manual_seed(0)
        N, L, S = 1000, 50, 384
        root = torch.rand(N, 3, generator=g) * torch.tensor([0.3, 0.3, 0.2]) - torch.tensor([0.15, 0.15, 0.1])
        s = torch.linspace(0, 1, L)[None, :, None]
        strands = (root[:, None] + s * torch.tensor([0.0, 0.15, 0.02])).requires_grad_()
        K = torch.tensor([[[1.2 * S, 0, (S - 1) / 2], [0, 1.2 * S, (S - 1) / 2], [0, 0, 1.0]]])
        cam = CameraBatch(K, torch.eye(3)[None], torch.tensor([[0.0, -0.05, 0.6]]), torch.tensor([S]), torch.tensor([S]))
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        out = render_strands(strands, cam, (S, S), 0.0005, torch.rand(N, 16), max_pairs=1 << 18)
        (out.silhouette.mean() + out.features.mean()).backward()
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        assert strands.grad.abs().sum() > 0
        print((peak - before) / 1024.0)
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    grown_mb = float(res.stdout.strip().splitlines()[-1])
    assert grown_mb < 1500.0, f"peak resident memory grew by {grown_mb:.0f} MB"
