"""Strand ribbons, strand rendering helpers and the neural hair renderer (hairlib.render)."""

from __future__ import annotations

import math

import pytest
import torch

from hairlib.geometry.cameras import CameraBatch
from hairlib.render import (NeuralHairRenderer, orientation_channels, render_orientations, render_strands,
                            strand_faces, strand_quads)


def pinhole(H: int, W: int, f: float, dtype=torch.float64, R=None, t=None) -> CameraBatch:
    K = torch.tensor([[[f, 0.0, (W - 1) / 2], [0.0, f, (H - 1) / 2], [0.0, 0.0, 1.0]]], dtype=dtype)
    R = torch.eye(3, dtype=dtype)[None] if R is None else R[None].to(dtype)
    t = torch.zeros(1, 3, dtype=dtype) if t is None else t[None].to(dtype)
    return CameraBatch(K, R, t, torch.tensor([W]), torch.tensor([H]))


def horizontal_strand(x0: float, x1: float, y: float, z: float, n: int = 25, dtype=torch.float64):
    s = torch.linspace(0, 1, n, dtype=dtype)
    return torch.stack([x0 + (x1 - x0) * s, torch.full_like(s, y), torch.full_like(s, z)], -1)[None]


def test_quads_face_the_camera_with_the_right_width():
    """Ribbon vertices sit +-half_width along the camera-plane normal of the strand's direction,
    whatever the camera's rotation."""
    a = 0.4
    R = torch.tensor([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    cam = pinhole(32, 32, 30.0, R=R, t=torch.tensor([0.0, 0.0, 1.0]))
    strands = torch.randn(3, 7, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(0)) * 0.1
    verts, faces, fs, fg = strand_quads(strands, cam, 0.002)
    v = verts.view(3, 7, 2, 3)
    off = (v[:, :, 0] - v[:, :, 1]) / 2
    assert torch.allclose(off.norm(dim=-1), torch.full((3, 7), 0.002, dtype=torch.float64))
    off_cam = off @ cam.R[0].T
    assert torch.allclose(off_cam[..., 2], torch.zeros(3, 7, dtype=torch.float64), atol=1e-12)  # in the image plane
    tang = torch.cat([strands[:, 1:2] - strands[:, :1], strands[:, 2:] - strands[:, :-2],
                      strands[:, -1:] - strands[:, -2:-1]], 1) @ cam.R[0].T
    assert torch.allclose((off_cam[..., :2] * tang[..., :2]).sum(-1), torch.zeros(3, 7, dtype=torch.float64),
                          atol=1e-9)  # normal to the projected tangent
    assert faces.shape == (3 * 6 * 2, 3) and fs.max() == 2 and fg.max() == 5
    assert torch.equal(strand_faces(3, 7)[0], faces)


@pytest.mark.parametrize("size", [128, 256, 512])
def test_ribbon_silhouette_matches_analytic_band(size):
    """A horizontal strand of half width w at depth z projects to a band of height 2 w f / z pixels
    (here 6.76 px, edges off the pixel grid). At the paper's settings (blur 1e-4, sigma 1e-5) the
    soft silhouette's 0.5-crossings lie within a pixel of the band's edges and its area per column
    within a pixel per edge; the hard coverage counts exactly the pixel centres inside the band.

    The soft band is wider than the analytic one (measured: +0.2 px at 128, +0.5 at 256, +1.3 at
    512 per column): each pixel outside takes p from several faces (both triangles of a quad, the
    neighbouring segments) and 1 - prod(1 - p) unites them, as PyTorch3D's silhouette does."""
    f, z = 0.9 * size, 1.0
    w = 0.0587 * 64 / size
    cam = pinhole(size, size, f)
    cy = (size - 1) / 2
    y_world = 0.013
    strand = horizontal_strand(-0.3, 0.3, y_world, z)
    out = render_strands(strand, cam, (size, size), w, faces_per_pixel=16, blur_radius=1e-4, sigma=1e-5)
    sil = out.silhouette
    top, bottom = cy + f * (y_world - w) / z, cy + f * (y_world + w) / z  # band edges (rows)
    col = size // 2
    profile = sil[:, col]
    assert abs(float(profile.sum()) - (bottom - top)) < 2.0  # within a pixel per edge

    def crossing(lo, hi):  # 0.5 level between rows lo and hi by linear interpolation
        a, b = float(profile[lo]), float(profile[hi])
        return lo + (0.5 - a) / (b - a) * (hi - lo)
    i_top = int((profile > 0.5).nonzero()[0])
    i_bot = int((profile > 0.5).nonzero()[-1])
    assert abs(crossing(i_top - 1, i_top) - top) < 1.0
    assert abs(crossing(i_bot, i_bot + 1) - bottom) < 1.0
    assert float(profile[int(math.ceil(top)) + 1:int(bottom)].min()) > 0.75  # no seam inside the band
    assert float(sil[int(bottom) + 4:].max()) < 1e-3 and float(sil[:int(top) - 3].max()) < 1e-3
    # the strand ends: half coverage at the cap positions (straight caps)
    u0, u1 = (size - 1) / 2 + f * -0.3 / z, (size - 1) / 2 + f * 0.3 / z
    row = int(round((top + bottom) / 2))
    on = (sil[row] > 0.5).nonzero()
    assert abs(float(on[0]) - u0) < 1.5 and abs(float(on[-1]) - u1) < 1.5
    hard = render_orientations(strand, cam, (size, size), w)
    rows = torch.arange(size, dtype=torch.float64)
    assert int(hard.mask[:, col].sum()) == int(((rows > top) & (rows < bottom)).sum())
    cols = torch.arange(size, dtype=torch.float64)
    assert int(hard.mask.sum()) == int(((rows > top) & (rows < bottom)).sum()) * int(((cols >= u0) & (cols <= u1)).sum())


def test_render_strands_gradcheck_through_ribbons():
    cam = pinhole(10, 10, 12.0)
    strands = torch.tensor([[[-0.31, -0.05, 1.0], [0.02, 0.04, 1.05], [0.29, -0.02, 1.1]]], dtype=torch.float64)
    feats = torch.rand(1, 3, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(2))

    def fn(s, c):
        out = render_strands(s, cam, (10, 10), 0.04, c, faces_per_pixel=4, blur_radius=0.2, sigma=5e-3,
                             gamma=0.05, znear=0.5, zfar=2.0)
        return out.silhouette, out.features

    # fast mode: random projections of the Jacobian (the full one is checked on the rasteriser itself)
    assert torch.autograd.gradcheck(fn, (strands.clone().requires_grad_(), feats.clone().requires_grad_()),
                                    eps=1e-6, atol=1e-5, rtol=1e-3, fast_mode=True)


def test_per_strand_features_and_occluder():
    cam = pinhole(32, 32, 30.0)
    a = horizontal_strand(-0.4, 0.4, -0.1, 1.0)
    b = horizontal_strand(-0.4, 0.4, 0.1, 1.0)
    strands = torch.cat([a, b])
    feats = torch.tensor([[1.0, 0.0], [0.0, 1.0]], dtype=torch.float64)
    out = render_strands(strands, cam, (32, 32), 0.03, feats)
    ra, rb = round(15.5 - 3), round(15.5 + 3)
    assert torch.allclose(out.features[ra, 16], feats[0], atol=1e-6)
    assert torch.allclose(out.features[rb, 16], feats[1], atol=1e-6)
    occ_v = torch.tensor([[-1.0, 0.0, 0.5], [1.0, 0.0, 0.5], [1.0, 1.0, 0.5], [-1.0, 1.0, 0.5]], dtype=torch.float64)
    occ_f = torch.tensor([[0, 1, 2], [0, 2, 3]])
    hidden = render_strands(strands, cam, (32, 32), 0.03, feats, occluder=(occ_v, occ_f))
    assert float(hidden.silhouette[rb, 16]) == 0.0 and float(hidden.silhouette[ra, 16]) > 0.99
    # the occluder's depth map, rasterised once, hides exactly what the mesh hides
    from hairlib.render.raster import occluder_depth_map

    depth = occluder_depth_map(occ_v, occ_f, cam, (32, 32))
    cached = render_strands(strands, cam, (32, 32), 0.03, feats, occluder=depth)
    assert torch.equal(cached.silhouette, hidden.silhouette) and torch.equal(cached.features, hidden.features)
    o_mesh = render_orientations(strands, cam, (32, 32), 0.03, occluder=(occ_v, occ_f))
    o_depth = render_orientations(strands, cam, (32, 32), 0.03, occluder=depth)
    assert torch.equal(o_mesh.channels, o_depth.channels) and float(o_mesh.mask[rb, 16]) == 0.0
    with pytest.raises(ValueError, match="occluder_depth must be"):
        render_strands(strands, cam, (32, 32), 0.03, feats, occluder=depth[:16])
    with pytest.raises(ValueError, match="features"):
        render_strands(strands, cam, (32, 32), 0.03, torch.ones(3, 2, dtype=torch.float64))


def test_orientation_channels_of_known_directions():
    cam = pinhole(32, 32, 30.0)
    horiz = horizontal_strand(-0.3, 0.3, 0.0113, 1.0)  # along image +x: theta = pi / 2
    s = torch.linspace(-0.3, 0.3, 25, dtype=torch.float64)
    vert = torch.stack([torch.full_like(s, 0.0113), s, torch.ones_like(s)], -1)[None]  # along +y: theta = 0
    diag = torch.stack([s, s, torch.ones_like(s)], -1)[None]  # down-right: theta = pi / 4
    for strand, theta in ((horiz, math.pi / 2), (vert, 0.0), (diag, math.pi / 4)):
        o = render_orientations(strand, cam, (32, 32), 0.03)
        m = o.mask > 0
        assert int(m.sum()) > 20
        expect = orientation_channels(torch.tensor(theta, dtype=torch.float64))
        d = (o.angle[m] - theta).abs()
        assert float(torch.minimum(d, math.pi - d).max()) < 1e-9
        if theta > 1e-3:
            assert torch.allclose(o.channels[m], expect.expand(int(m.sum()), 4), atol=1e-9)
        assert float(o.channels[~m].abs().max()) == 0.0
    ch = orientation_channels(torch.linspace(0, math.pi * 0.999, 50))
    assert float(ch.min()) >= 0.0 and float(ch.max()) <= 1.0


def test_neural_renderer_shapes_range_and_gradients():
    torch.manual_seed(0)
    net = NeuralHairRenderer(base=4, levels=3)
    app = torch.rand(2, 16, 30, 22, requires_grad=True)  # not a multiple of 4: padded and cropped
    ori = torch.rand(2, 4, 30, 22)
    rgb = net(app, ori)
    assert rgb.shape == (2, 3, 30, 22)
    assert float(rgb.detach().min()) >= 0.0 and float(rgb.detach().max()) <= 1.0
    rgb.mean().backward()
    assert app.grad.abs().sum() > 0 and all(p.grad is not None for p in net.parameters())
    img = net.render(torch.rand(16, 16, 16), torch.rand(16, 16, 4))
    assert img.shape == (16, 16, 3)
    with pytest.raises(ValueError):
        net(torch.rand(1, 15, 8, 8), ori[:1, :, :8, :8])


def test_neural_renderer_fits_a_tiny_image():
    """Adam steps on one image lower the L1 loss (the training path works end to end)."""
    torch.manual_seed(0)
    net = NeuralHairRenderer(base=4, levels=2)
    app, ori = torch.rand(1, 16, 16, 16), torch.rand(1, 4, 16, 16)
    target = torch.tensor([0.9, 0.2, 0.6]).view(1, 3, 1, 1).expand(1, 3, 16, 16)
    opt = torch.optim.Adam(net.parameters(), 1e-2)
    losses = []
    for _ in range(10):
        loss = (net(app, ori) - target).abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.7 * losses[0]


def test_per_point_and_per_strand_features_agree():
    """Per-point features constant along each strand blend to the per-strand result; a gradient
    reaches each strand's features only through the pixels it covers."""
    cam = pinhole(24, 24, 24.0)
    strands = torch.cat([horizontal_strand(-0.3, 0.3, -0.061, 1.0, n=9), horizontal_strand(-0.3, 0.3, 0.083, 1.1, n=9)])
    per_strand = torch.tensor([[0.2, 0.9, 0.4], [0.7, 0.1, 0.5]], dtype=torch.float64, requires_grad=True)
    per_point = per_strand.detach()[:, None, :].expand(2, 9, 3).clone().requires_grad_()
    a = render_strands(strands, cam, (24, 24), 0.02, per_strand)
    b = render_strands(strands, cam, (24, 24), 0.02, per_point)
    assert torch.allclose(a.features, b.features, atol=1e-12)
    assert torch.allclose(a.silhouette, b.silhouette)
    a.features[..., 0].sum().backward()
    b.features[..., 0].sum().backward()
    assert torch.allclose(per_point.grad.sum(1), per_strand.grad, atol=1e-9)
    assert float(per_strand.grad[:, 0].min()) > 0 and float(per_strand.grad[:, 1:].abs().max()) == 0.0


def test_view_where_no_strand_lands_renders_empty_with_gradients():
    """A strand outside the view (behind the camera's field) gives an empty image, not an error."""
    cam = pinhole(16, 16, 15.0)
    strands = horizontal_strand(5.0, 6.0, 0.0, 1.0).requires_grad_(True)  # far right of the view
    out = render_strands(strands, cam, (16, 16), 0.03, torch.ones(1, 2, dtype=torch.float64))
    assert float(out.silhouette.abs().sum()) == 0.0
    out.silhouette.sum().backward()
    assert strands.grad is not None and float(strands.grad.abs().sum()) == 0.0
