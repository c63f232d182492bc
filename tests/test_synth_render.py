"""Tests of hairlib.synth.cameras and hairlib.synth.render on tiny synthetic geometry."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.ndimage import maximum_filter

from hairlib.io.scene_types import Camera
from hairlib.io.strandset import StrandSet
from hairlib.geometry.rigs import distance_for_sphere, intrinsics, look_at
from hairlib.synth.cameras import camera_rig
from hairlib.synth.render import (
    MELANIN_GROUPS, default_strand_radius, melanin_groups, multijitter_count, render_views, write_curve_file,
)


def _ball(center=(0.0, 0.0, 0.0), radius=0.1, subdiv=3):
    m = trimesh.creation.icosphere(subdivisions=subdiv, radius=radius)
    return m.vertices + np.asarray(center), m.faces


def _hair(n=400, length=0.12, num_points=24, seed=0):
    """Strands rooted on the upper half of the r = 0.1 ball, growing out and falling down."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d[:, 1] = np.abs(d[:, 1]) + 0.2
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    s = np.linspace(0.0, length, num_points)[None, :, None]
    pts = 0.1 * d[:, None] + 0.25 * d[:, None] * s + np.array([0.0, -1.0, 0.0]) * 3.0 * s**2
    return StrandSet.from_array(pts)


def _front_camera(width, height, distance=0.6, fov=30.0, K=None):
    R, t = look_at((0.0, 0.0, distance), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    return Camera(K=intrinsics(width, height, fov) if K is None else K, R=R, t=t, width=width, height=height)


def test_look_at_opencv_convention():
    R, t = look_at((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    cam = Camera(K=intrinsics(100, 80, 40.0), R=R, t=t, width=100, height=80)
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(cam.center, [0, 0, 1])
    uv, z = cam.project(np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]]))
    assert np.allclose(uv[0], [49.5, 39.5]) and np.isclose(z[0], 1.0)
    assert uv[1, 0] > 49.5 + 5  # world +x is to the right when looking at the face from +z
    assert uv[2, 1] < 39.5 - 5  # world +y is up (smaller v)
    with pytest.raises(ValueError, match="parallel"):
        look_at((0.0, 1.0, 0.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0))


@pytest.mark.parametrize("layout", ["mixed", "ring", "elevated", "top"])
def test_camera_rig_layouts(layout):
    target = np.array([0.01, 0.3, -0.02])
    cams = camera_rig(16, 320, 240, target=target, distance=0.7, layout=layout, seed=3)
    assert len(cams) == 16
    elev = []
    for c in cams:
        uv, z = c.project(target)
        assert np.allclose(uv, [159.5, 119.5], atol=1e-6) and np.isclose(z, 0.7)
        assert np.isclose(np.linalg.norm(c.center - target), 0.7)
        elev.append(np.degrees(np.arcsin((c.center - target)[1] / 0.7)))
        up_img = c.project(target + np.array([0.0, 0.01, 0.0]))[0]
        assert up_img[1] < 119.5  # +y up in every view
    elev = np.array(elev)
    if layout == "mixed":
        assert (elev < 15).sum() >= 8 and ((elev > 30) & (elev < 50)).sum() >= 3 and (elev > 70).sum() in (1, 2)
    elif layout == "ring":
        assert np.all(elev < 15)
    elif layout == "top":
        assert np.all(elev > 50)
    again = camera_rig(16, 320, 240, target=target, distance=0.7, layout=layout, seed=3)
    assert all(np.array_equal(a.R, b.R) for a, b in zip(cams, again))


def test_camera_rig_validation_and_fill():
    for kw in ({"num_views": 0}, {"width": 32}, {"height": 5000}, {"layout": "spiral"}, {"distance": -1.0}):
        args = {"num_views": 4, "width": 128, "height": 128, "target": np.zeros(3), "distance": 1.0} | kw
        with pytest.raises(ValueError, match="synth/cameras.py"):
            camera_rig(**args)
    d = distance_for_sphere(0.2, 256, 192, 30.0, fill=0.9)
    cam = camera_rig(1, 256, 192, target=np.zeros(3), distance=d, layout="ring")[0]
    # the sphere's silhouette spans 90% of the shorter side: its tangent ray hits v = cy +- 0.45 H
    R_ang = np.arcsin(0.2 / d)
    assert np.isclose(np.tan(R_ang) * cam.K[1, 1], 0.45 * 192, rtol=1e-9)


@pytest.mark.parametrize("size,K_shift", [((96, 96), (0.0, 0.0)), ((128, 80), (0.0, 0.0)), ((112, 72), (7.0, -5.0))])
def test_marker_lands_on_projected_pixel(size, K_shift):
    """A small sphere at X appears (bust-mask centroid) where Camera.project puts X, within 1 px."""
    w, h = size
    K = intrinsics(w, h, 30.0)
    K[0, 2] += K_shift[0]
    K[1, 2] += K_shift[1]
    cam = _front_camera(w, h, K=K)
    for X in (np.array([-0.06, 0.04, 0.05]), np.array([0.07, -0.03, -0.1])):
        v, f = _ball(X, 0.006, subdiv=3)
        view = render_views(v, f, StrandSet.from_list([]), [cam], spp=1, mask_spp=16)[0]
        m = view.bust_mask
        assert m.sum() > 3 and view.hair_mask.max() == 0
        rows, cols = np.mgrid[0:h, 0:w]
        centroid = np.array([(cols * m).sum(), (rows * m).sum()]) / m.sum()
        uv, _ = cam.project(X)
        assert np.linalg.norm(centroid - uv) < 1.0, (centroid, uv)


def _scene_views(cams, spp=4, mask_spp=8, seed=0):
    v, f = _ball()
    return render_views(v, f, _hair(), cams, spp=spp, mask_spp=mask_spp, seed=seed)


def test_masks_rgb_and_determinism():
    cams = [_front_camera(96, 80)] + camera_rig(1, 96, 80, target=np.zeros(3), distance=0.6, layout="top")
    views = _scene_views(cams)
    for view in views:
        assert view.rgb.shape == (80, 96, 3) and view.rgb.dtype == np.uint8
        for m in (view.hair_mask, view.bust_mask):
            assert m.shape == (80, 96) and m.dtype == np.float32 and m.min() >= 0.0 and m.max() <= 1.0
        assert view.hair_mask.sum() > 50 and view.bust_mask.sum() > 20
        assert np.all(view.hair_mask + view.bust_mask <= 1.0 + 1e-5)
        bg = (view.hair_mask == 0) & (view.bust_mask == 0)
        assert np.all(np.isinf(view.depth[bg])) and np.all(np.isfinite(view.depth[~bg]))
        # a plain background, a lit non-uniform subject
        # box filter: no spill into bg. The RGB pass (stratified, spp samples) and the label pass
        # (independent, mask_spp samples) probe different points of a pixel, so a pixel with a
        # sliver of hair may show it in RGB with a zero mask; pixels with no coverage in their
        # 3x3 neighbourhood must be exactly the background, and slivers must be rare.
        far = maximum_filter(view.hair_mask + view.bust_mask, 3) == 0
        assert far.sum() > 0.3 * bg.sum()
        assert np.ptp(view.rgb[far].astype(int), axis=0).max() <= 1
        bg_value = np.median(view.rgb[far].astype(int), axis=0)
        assert (np.abs(view.rgb[bg].astype(int) - bg_value).max(1) > 1).mean() < 0.03
        fg = view.rgb[(view.bust_mask > 0.99)].astype(float).mean(1)
        assert fg.std() > 3.0
        # anti-aliasing: fractional coverage exists
        assert np.any((view.hair_mask > 0.05) & (view.hair_mask < 0.95))
    again = _scene_views(cams)
    for a, b in zip(views, again):
        assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.hair_mask, b.hair_mask)
        assert np.array_equal(a.depth, b.depth)
    other = _scene_views(cams[:1], seed=1)[0]
    assert not np.array_equal(other.rgb, views[0].rgb)


def test_depth_is_z_depth_of_plane_and_sphere():
    w, h = 96, 64
    cam = _front_camera(w, h, distance=0.6, fov=60.0)
    # a plane z = -0.1 (world) facing the camera: z-depth 0.7 everywhere, ray distance up to 15% more
    quad_v = np.array([[-2, -2, -0.1], [2, -2, -0.1], [2, 2, -0.1], [-2, 2, -0.1]], float)
    quad_f = np.array([[0, 1, 2], [0, 2, 3]])
    d = render_views(quad_v, quad_f, StrandSet.from_list([]), [cam], spp=1, mask_spp=4)[0].depth
    assert np.all(np.isfinite(d))
    assert np.allclose(d, 0.7, rtol=1e-4)
    # a sphere: analytic first hit along each pixel-centre ray
    c, r = np.array([0.03, -0.02, 0.0]), 0.15
    v, f = _ball(c, r, subdiv=5)
    view = render_views(v, f, StrandSet.from_list([]), [cam], spp=1, mask_spp=4)[0]
    u, vv = np.meshgrid(np.arange(w), np.arange(h))
    rays = np.stack([u, vv, np.ones_like(u)], -1) @ np.linalg.inv(cam.K).T  # camera frame, z = 1
    cc = cam.R @ c + cam.t
    a = (rays**2).sum(-1)
    b = -2 * rays @ cc
    disc = b**2 - 4 * a * (cc @ cc - r**2)
    inside = (view.bust_mask == 1.0) & (disc > 0.05 * b**2)
    assert inside.sum() > 200
    z_true = (-b[inside] - np.sqrt(disc[inside])) / (2 * a[inside])  # scale of a z = 1 ray is the z-depth
    assert np.allclose(view.depth[inside], z_true, rtol=0.01)


def test_visible_strand_points_fall_in_hair_mask():
    cams = camera_rig(2, 128, 128, target=np.array([0.0, 0.0, 0.0]), distance=0.75, layout="ring", seed=1)
    hair = _hair(n=600)
    v, f = _ball()
    views = render_views(v, f, hair, cams, spp=1, mask_spp=8)
    for cam, view in zip(cams, views):
        uv, z = cam.project(hair.points)
        px = np.round(uv).astype(int)
        ok = (px[:, 0] >= 0) & (px[:, 0] < 128) & (px[:, 1] >= 0) & (px[:, 1] < 128)
        px, z = px[ok], z[ok]
        visible = z <= view.depth[px[:, 1], px[:, 0]] + 0.003
        assert visible.sum() > 500
        # The test hair is sparse (600 strands): an isolated strand ~0.6 px wide covers 0.3-0.6
        # of the pixel nearest a point on it (quantised to 1/8 by mask_spp), so "> 0.5 at that
        # pixel" is a property of dense hair only. Here: some hair in the point's pixel, and
        # half-covered hair pixels within its 3x3 neighbourhood.
        rows, cols = px[visible, 1], px[visible, 0]
        assert (view.hair_mask[rows, cols] > 0).mean() >= 0.98
        assert (maximum_filter(view.hair_mask, 3)[rows, cols] > 0.5).mean() >= 0.98
        assert view.hair_mask.mean() < 0.3
        # points hidden behind the ball are not all "visible"
        assert (~visible).sum() > 100


def test_validation_and_radius(tmp_path):
    v, f = _ball()
    cam = _front_camera(64, 64)
    with pytest.raises(ValueError, match="synth/render.py"):
        render_views(v, f + len(v), StrandSet.from_list([]), [cam])
    with pytest.raises(ValueError, match="hair_color"):
        render_views(v, f, _hair(5), [cam], hair_color="green")
    bad = Camera(K=np.diag([100.0, 120.0, 1.0]), R=cam.R, t=cam.t, width=64, height=64)
    with pytest.raises(ValueError, match="square pixels"):
        render_views(v, f, StrandSet.from_list([]), [bad])
    hair = _hair(10)
    r = default_strand_radius(hair, [cam])
    foot = cam.project(hair.points.mean(0))[1] / cam.K[0, 0]
    assert np.isclose(2 * r / foot, 0.6)
    n = write_curve_file(tmp_path / "c.txt", StrandSet.from_list([hair.strand(0), hair.strand(1)[:1]]), 1e-4)
    blocks = (tmp_path / "c.txt").read_text().strip().split("\n\n")
    assert n == 1 and len(blocks) == 1 and len(blocks[0].splitlines()) == 24
    assert np.allclose(np.loadtxt(blocks[0].splitlines())[:, :3], hair.strand(0), atol=1e-6)


def test_melanin_groups_and_sample_counts():
    group, scale = melanin_groups(1000, 0.3, seed=4)
    assert group.shape == (1000,) and scale.shape == (MELANIN_GROUPS,)
    assert np.array_equal(np.bincount(group), np.full(MELANIN_GROUPS, 1000 // MELANIN_GROUPS))  # equal counts
    assert np.all(np.diff(scale) > 0)  # groups ordered by multiplier
    assert abs(np.log(scale).mean()) < 0.05 and 0.25 < np.log(scale).std() < 0.33  # binned N(0, 0.3^2) logs
    again, s2 = melanin_groups(1000, 0.3, seed=4)
    assert np.array_equal(group, again) and np.array_equal(scale, s2)
    assert not np.array_equal(group, melanin_groups(1000, 0.3, seed=5)[0])
    g0, s0 = melanin_groups(1000, 0.0, seed=4)
    assert np.all(g0 == 0) and s0.tolist() == [1.0]
    with pytest.raises(ValueError, match="melanin_jitter"):
        melanin_groups(10, -0.1, seed=0)
    assert [multijitter_count(n) for n in (1, 8, 16, 32, 48, 64)] == [1, 8, 16, 35, 48, 64]


def test_melanin_jitter_varies_colour_not_geometry():
    """Per-strand melanin jitter: same masks and depth, different colours between strands.
    A comb of 12 parallel vertical strands, each ~2.4 px wide, 5 px apart, in front of the ball: the spread
    of the strands' mean brightness is lighting only without jitter, larger with it."""
    cam = _front_camera(96, 96, distance=0.5)
    v, f = _ball()
    xs = np.linspace(-0.06, 0.06, 12)
    y = np.linspace(0.05, -0.05, 12)
    comb = StrandSet.from_array(np.stack([np.stack([np.full_like(y, x), y, np.full_like(y, 0.12)], -1) for x in xs]))
    flat, jit = (render_views(v, f, comb, [cam], spp=16, mask_spp=8, strand_radius=0.0025, melanin_jitter=mj)[0]
                 for mj in (0.0, 1.0))
    assert np.array_equal(flat.hair_mask, jit.hair_mask) and np.array_equal(flat.depth, jit.depth)
    cols = np.rint(cam.project(np.stack([xs, np.zeros(12), np.full(12, 0.12)], -1))[0][:, 0]).astype(int)
    rows = slice(40, 56)
    assert np.all(flat.hair_mask[rows, cols] > 0.9) and flat.hair_mask[rows].mean() < 0.7  # separate strands
    # per-strand brightness ratio to the uniform render: lighting cancels, melanin does not
    other = render_views(v, f, comb, [cam], spp=16, mask_spp=8, strand_radius=0.0025, melanin_jitter=0.0, seed=1)[0]
    level = {k: np.log([x.rgb[rows, c].astype(float).mean() for c in cols]) for k, x in
             (("flat", flat), ("jit", jit), ("other", other))}
    noise, jitter = np.std(level["other"] - level["flat"]), np.std(level["jit"] - level["flat"])
    print(f"per-strand log-brightness change: other seed {noise:.3f}, melanin jitter 1.0 {jitter:.3f}")
    assert noise < 0.1 and jitter > 0.25 and jitter > 4 * noise
    with pytest.raises(ValueError, match="sampler"):
        render_views(v, f, comb, [cam], sampler="sobol")
    with pytest.raises(ValueError, match="melanin_jitter"):
        render_views(v, f, comb, [cam], melanin_jitter=float("nan"))
