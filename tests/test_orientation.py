"""Gabor orientation maps (hairlib.preprocess.orientation): convention, bank, accuracy, files."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy import ndimage as ndi

from hairlib.preprocess import orientation as O
from hairlib.preprocess.orientation import (
    VAR_UNIFORM, OrientationConfig, OrientationMap, angle_to_direction, compute_orientation_dir,
    direction_to_angle, gabor_bank, load_orientation, orientation_map, orientation_preview,
    preprocess_grey, save_orientation, strand_orientation_gt, undirected_angle_error,
)


def grating(angle: float, h: int = 64, w: int = 64, freq: float = 0.23, noise: float = 0.0, seed: int = 0):
    """Grey sinusoid whose stripes run along (sin a, cos a) (image x right, y down); contrast 0.8,
    Gaussian noise of std ``noise`` x contrast."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    g = 0.5 + 0.4 * np.cos(2 * math.pi * freq * (x * math.cos(angle) - y * math.sin(angle)))
    g += np.random.default_rng(seed).normal(0.0, noise * 0.8, g.shape)
    return g.astype(np.float32)


def texture(h: int, w: int, seed: int = 0) -> np.ndarray:
    """Random oriented-ish texture: smoothed noise, (h, w, 3) uint8."""
    g = ndi.gaussian_filter(np.random.default_rng(seed).random((h, w)), 1.2)
    g = (g - g.min()) / (g.max() - g.min())
    return np.repeat((g * 255).astype(np.uint8)[:, :, None], 3, axis=2)


def test_convention_direction_roundtrip():
    assert np.allclose(angle_to_direction(0.0), [0.0, 1.0])  # vertical line, pointing down (+y)
    assert np.allclose(angle_to_direction(math.pi / 2), [1.0, 0.0])  # horizontal, towards +x
    a = np.random.default_rng(0).uniform(0, math.pi, 200)
    d = angle_to_direction(a)
    assert np.allclose(np.linalg.norm(d, axis=-1), 1.0)
    assert np.allclose(direction_to_angle(d), a)
    assert np.allclose(direction_to_angle(-3.0 * d), a)  # undirected, any length
    assert np.all((direction_to_angle(d) >= 0) & (direction_to_angle(d) < math.pi))
    assert direction_to_angle(np.array([1.0, 1.0])) == pytest.approx(math.pi / 4)
    assert undirected_angle_error(0.01, math.pi - 0.01) == pytest.approx(0.02)
    with pytest.raises(ValueError, match="non-zero"):
        direction_to_angle(np.array([[1.0, 0.0], [0.0, 0.0]]))


def test_bank_matches_opencv_and_skimage_mapping():
    """Our bin b is cv2.getGaborKernel(theta = pi - b) and skimage gabor_kernel(theta = pi - b):
    theta is the direction of the carrier (normal to the stripes), our b the stripe direction."""
    cfg = OrientationConfig()
    bank = gabor_bank(cfg)
    assert bank.shape == (180, 17, 17) and bank.dtype == np.float32
    for i in (0, 17, 45, 90, 133):
        b = i * math.pi / 180
        k = cv2.getGaborKernel((17, 17), cfg.sigma_x, math.pi - b, 1 / cfg.frequency,
                               cfg.sigma_x / cfg.sigma_y, 0.0, ktype=cv2.CV_64F)
        assert np.allclose(bank[i] * 2 * math.pi * cfg.sigma_x * cfg.sigma_y, k, atol=1e-6)
        # the kernel is constant along its stripe direction (sin b, cos b) near the centre
        d = angle_to_direction(b)
        along = ndi.map_coordinates(bank[i].astype(np.float64), [[8 + d[1] * 2], [8 + d[0] * 2]], order=3)[0]
        across = ndi.map_coordinates(bank[i].astype(np.float64), [[8 - d[0] * 2], [8 + d[1] * 2]], order=3)[0]
        assert along > 0.5 * bank[i, 8, 8] and across < 0.1 * bank[i, 8, 8]


@pytest.mark.parametrize("deg", [0, 17, 45, 90, 133])
def test_grating_angle_with_noise(deg):
    a = math.radians(deg)
    om = orientation_map(grating(a, noise=0.1, seed=deg))
    err = np.degrees(undirected_angle_error(om.angle, a))
    assert np.median(err) < 2.0
    clean = orientation_map(grating(a))
    assert np.median(np.degrees(undirected_angle_error(clean.angle, a))) < 0.5


@pytest.mark.parametrize("deg", [15, 30, 60, 120, 150])
def test_drawn_lines_angle_not_mirrored(deg):
    """Anti-aliased 1 px lines drawn with cv2.line along (sin a, cos a) at oblique angles (where
    a mirrored a -> pi - a or swapped-axis convention would show, unlike near-vertical hair):
    the map gives a, not pi - a or pi / 2 - a."""
    a = math.radians(deg)
    d, nrm = np.array([math.sin(a), math.cos(a)]), np.array([-math.cos(a), math.sin(a)])
    img = np.zeros((96, 96), np.uint8)
    for k in range(-30, 31):
        c = np.array([48.0, 48.0]) + 5.0 * k * nrm
        p0, p1 = np.rint(16 * (c - 150 * d)).astype(int), np.rint(16 * (c + 150 * d)).astype(int)
        cv2.line(img, tuple(int(v) for v in p0), tuple(int(v) for v in p1), 255, 1, cv2.LINE_AA, shift=4)
    est = orientation_map(img).angle[24:72, 24:72]
    assert np.degrees(np.median(undirected_angle_error(est, a))) < 1.0
    assert np.degrees(np.median(undirected_angle_error(est, math.pi - a))) > 25.0
    assert np.degrees(np.median(undirected_angle_error(est, math.pi / 2 - a))) > 25.0


def test_matches_official_formula_bruteforce():
    """Reference: the official script's steps (scipy convolve mode='wrap' of the DoG image with
    every kernel, argmax, paper's Var with min over three wraps) on a small image."""
    img = texture(40, 48, seed=3)
    cfg = OrientationConfig()
    g = preprocess_grey(img, cfg)
    resp = np.abs(np.stack([ndi.convolve(g.astype(np.float64), k.astype(np.float64), mode="wrap")
                            for k in gabor_bank(cfg)]))
    idx = resp.argmax(0)
    a = idx * math.pi / 180
    b = (np.arange(180) * math.pi / 180)[:, None, None]
    dist = np.minimum(np.abs(a - b), np.minimum(np.abs(a - b + math.pi), np.abs(a - b - math.pi)))
    var = (resp / resp.sum(0) * dist ** 2).sum(0)
    om = orientation_map(img, cfg)
    same = np.isclose(om.angle, a, atol=1e-6)
    assert same.mean() > 0.995
    assert np.allclose(om.variance[same], var[same], rtol=1e-4, atol=1e-6)
    assert np.allclose(om.confidence, np.minimum(1 / om.variance.astype(np.float64) ** 2, cfg.confidence_cap), rtol=1e-5)


def test_dog_matches_skimage():
    import skimage.filters as skf
    img = texture(50, 60, seed=1)
    grey = (img[..., 0].astype(np.float64) * sum(O.GREY_WEIGHTS)) / 255.0
    ref = skf.difference_of_gaussians(grey, 0.4, 10)
    assert np.allclose(preprocess_grey(img), ref, atol=2e-5)
    assert np.allclose(preprocess_grey(img, OrientationConfig(dog=False)), grey, atol=1e-6)


def test_fft_direct_and_tiled_agree(monkeypatch):
    img = texture(70, 90, seed=5)
    fft = orientation_map(img)
    direct = orientation_map(img, OrientationConfig(method="direct"))
    bins = np.round(np.abs(fft.angle - direct.angle) / (math.pi / 180))
    assert (np.minimum(bins, 180 - bins) <= 1).mean() > 0.99
    assert (fft.angle == direct.angle).mean() > 0.99
    monkeypatch.setattr(O, "_STACK_BUDGET", 180 * 30 * 30 * 4)  # force wrap-padded 24 px tiles
    monkeypatch.setattr(O, "_TILE", 24)
    tiled = orientation_map(img)
    same = tiled.angle == fft.angle
    assert same.mean() > 0.99
    assert np.allclose(tiled.variance[same], fft.variance[same], atol=1e-5)


def test_steerable_basis_reconstructs_bank():
    """The "fft" path filters with K angular-harmonic kernels: G_b = sum_k U[b, k] Q_k to
    float32 precision, K = 31 << 180 for the paper's bank; a coarse bank keeps all A kernels."""
    cfg = OrientationConfig()
    U, Q = O._basis(cfg)
    assert U.shape == (180, 31) and Q.shape == (31, 17, 17)
    bank = gabor_bank(cfg).astype(np.float64)
    rec = np.einsum("bk,kij->bij", U.astype(np.float64), Q)
    rel = np.linalg.norm((rec - bank).reshape(180, -1), axis=1) / np.linalg.norm(bank.reshape(180, -1), axis=1)
    assert rel.max() < 1e-6
    b = np.arange(180) * math.pi / 180
    assert np.allclose(U[:, 0], 1.0) and np.allclose(U[:, 1], np.cos(2 * b), atol=1e-6)
    assert np.allclose(U[:, 16], np.sin(2 * b), atol=1e-6)
    assert np.allclose(Q, Q[:, ::-1, ::-1], atol=1e-12)  # point symmetric: real spectra
    U8, Q8 = O._basis(OrientationConfig(num_angles=8))
    assert np.array_equal(U8, np.eye(8, dtype=np.float32))
    assert np.allclose(Q8, gabor_bank(OrientationConfig(num_angles=8)), atol=1e-7)


def test_fft_odd_sizes_phase_and_uneven_tiles(monkeypatch):
    """Non-FFT-friendly sizes (wrap-padded to a fast length), a non-zero phase (complex
    spectra) and uneven tiles all give the direct method's angles and variances."""
    img = texture(61, 83, seed=7)
    for cfg_kw in ({}, {"phase": 0.7}, {"num_angles": 12}):
        fft = orientation_map(img, OrientationConfig(**cfg_kw))
        direct = orientation_map(img, OrientationConfig(method="direct", **cfg_kw))
        same = fft.angle == direct.angle
        assert same.mean() > 0.99, cfg_kw
        assert np.allclose(fft.variance[same], direct.variance[same], rtol=1e-4, atol=1e-6), cfg_kw
    whole = orientation_map(img)
    monkeypatch.setattr(O, "_TILE", 19)  # rows 16+16+16+13, cols 4 x 17 + 15
    assert O._tiles(61, 83, 31, 8) == (16, 17)
    tiled = orientation_map(img)
    same = tiled.angle == whole.angle
    assert same.mean() > 0.99
    assert np.allclose(tiled.variance[same], whole.variance[same], rtol=1e-4, atol=1e-6)


def test_variance_clean_below_noise_and_ranges():
    clean = orientation_map(grating(0.6))
    noise = orientation_map(np.random.default_rng(2).random((64, 64)).astype(np.float32))
    assert np.median(clean.variance) < 0.5 * np.median(noise.variance)
    assert np.median(clean.confidence) > 10 * np.median(noise.confidence)
    for om in (clean, noise):
        assert om.angle.dtype == om.variance.dtype == om.confidence.dtype == np.float32
        assert om.angle.min() >= 0 and om.angle.max() < math.pi
        assert om.variance.min() >= 0 and om.variance.max() <= math.pi ** 2 / 4
    cap = OrientationConfig(confidence_cap=50.0)
    assert orientation_map(grating(0.6), cap).confidence.max() == pytest.approx(50.0)


def test_flat_image_and_mask():
    flat = orientation_map(np.full((32, 40), 0.5, np.float32))
    assert np.all(flat.confidence == 0) and np.all(flat.angle == 0)
    assert np.allclose(flat.variance, VAR_UNIFORM)
    mask = np.zeros((64, 64), np.float32)
    mask[10:40, 20:50] = 1.0
    om = orientation_map(grating(1.0), mask=mask)
    assert np.all(om.confidence[mask < 0.5] == 0) and np.all(om.confidence[mask >= 0.5] > 0)
    assert np.allclose(om.variance[mask < 0.5], VAR_UNIFORM)


def test_preview_colours_and_mask():
    mask = np.zeros((64, 64), bool)
    mask[8:56, 16:48] = True
    om = orientation_map(grating(0.0), mask=mask)
    png = orientation_preview(om, mask)
    assert png.shape == (64, 64, 3) and png.dtype == np.uint8
    assert np.all(png[~mask] == 0) and png[mask].max() > 0
    sq = OrientationMap(angle=np.array([[0.0, math.pi / 2, math.pi - 1e-4]], np.float32),
                        variance=np.full((1, 3), 0.1, np.float32), confidence=np.ones((1, 3), np.float32))
    rgb = orientation_preview(sq, conf_scale=1.0)[0].astype(int)
    assert rgb[0].tolist() == [255, 0, 0]  # a = 0: red
    assert rgb[1, 0] < 10 and rgb[1, 1] > 245 and rgb[1, 2] > 245  # a = pi/2: cyan
    assert rgb[2, 0] > 245  # a -> pi wraps back to red
    with pytest.raises(ValueError, match="mask shape"):
        orientation_preview(om, np.ones((3, 3)))


def test_save_load_roundtrip_and_errors(tmp_path: Path):
    om = orientation_map(grating(0.3, 24, 30))
    save_orientation(tmp_path / "m.npz", om, OrientationConfig())
    back = load_orientation(tmp_path / "m.npz")
    for k in ("angle", "variance", "confidence"):
        assert np.array_equal(getattr(back, k), getattr(om, k))
    (tmp_path / "bad.npz").write_bytes(b"not a zip file at all")
    with pytest.raises(ValueError, match="bad.npz"):
        load_orientation(tmp_path / "bad.npz")
    np.savez(tmp_path / "nokey.npz", angle=om.angle, variance=om.variance)
    with pytest.raises(ValueError, match="nokey.npz: missing key 'confidence'"):
        load_orientation(tmp_path / "nokey.npz")
    np.savez(tmp_path / "range.npz", angle=om.angle + 4.0, variance=om.variance, confidence=om.confidence)
    with pytest.raises(ValueError, match="range.npz: key 'angle'"):
        load_orientation(tmp_path / "range.npz")


def test_bad_inputs():
    with pytest.raises(ValueError, match="orientation_map: expected"):
        orientation_map(np.zeros((8, 8, 3), np.float32))
    with pytest.raises(ValueError, match="non-finite"):
        orientation_map(np.full((8, 8), np.nan, np.float32))
    with pytest.raises(ValueError, match="mask shape"):
        orientation_map(np.zeros((8, 8), np.float32), mask=np.ones((8, 9)))
    with pytest.raises(ValueError, match="orientation.kernel_size"):
        orientation_map(np.zeros((8, 8), np.float32), OrientationConfig(kernel_size=16))
    with pytest.raises(ValueError, match="orientation.method"):
        OrientationConfig(method="gpu").validate()  # type: ignore[arg-type]


def test_compute_orientation_dir(tmp_path: Path):
    scene = tmp_path / "scene"
    masks = tmp_path / "masks"  # the masks rule's output, the only mask input
    (scene / "images").mkdir(parents=True)
    (masks / "hair").mkdir(parents=True)
    for i, a in enumerate((0.2, 1.3)):
        g = (grating(a, 40, 56) * 255).astype(np.uint8)
        cv2.imwrite(str(scene / "images" / f"{i:03d}.png"), np.repeat(g[:, :, None], 3, axis=2))
        m = np.zeros((40, 56), np.uint8)
        m[5:35, 10:50] = 255
        cv2.imwrite(str(masks / "hair" / f"{i:03d}.png"), m)
    out = tmp_path / "orient"
    compute_orientation_dir(scene, out, masks_dir=masks)
    for i, a in enumerate((0.2, 1.3)):
        om = load_orientation(out / f"{i:03d}.npz")
        assert om.shape == (40, 56)
        inside = om.confidence > 0
        assert inside.sum() == 30 * 40
        assert np.median(undirected_angle_error(om.angle[inside], a)) < math.radians(2)
        png = cv2.imread(str(out / f"{i:03d}.png"))
        assert png.shape == (40, 56, 3) and png[0, 0].max() == 0
    (scene / "images" / "002.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    with pytest.raises(ValueError, match="002.png"):
        compute_orientation_dir(scene, out, masks_dir=masks)
    with pytest.raises(ValueError, match="missing images folder"):
        compute_orientation_dir(tmp_path / "nowhere", out, masks_dir=masks)


def test_compute_orientation_dir_missing_mask_names_view(tmp_path: Path):
    """A view without its hair mask in the masks folder stops the run (no silent unmasked map);
    a scene-folder mask is not a substitute; a mask of the wrong size is named too."""
    scene, masks = tmp_path / "scene", tmp_path / "masks"
    (scene / "images").mkdir(parents=True)
    (scene / "masks" / "hair").mkdir(parents=True)
    (masks / "hair").mkdir(parents=True)
    for i in range(2):
        g = (grating(0.5, 32, 32) * 255).astype(np.uint8)
        cv2.imwrite(str(scene / "images" / f"{i:03d}.png"), g)
        cv2.imwrite(str(scene / "masks" / "hair" / f"{i:03d}.png"), np.full((32, 32), 255, np.uint8))
    cv2.imwrite(str(masks / "hair" / "000.png"), np.full((32, 32), 255, np.uint8))
    with pytest.raises(ValueError, match=r"view 001: hair mask .*masks/hair/001\.png not found"):
        compute_orientation_dir(scene, tmp_path / "o", masks_dir=masks)
    cv2.imwrite(str(masks / "hair" / "001.png"), np.full((16, 32), 255, np.uint8))
    with pytest.raises(ValueError, match=r"view 001: hair mask .*001\.png is 32x16"):
        compute_orientation_dir(scene, tmp_path / "o", masks_dir=masks)
    with pytest.raises(ValueError, match="masks folder not found"):
        compute_orientation_dir(scene, tmp_path / "o", masks_dir=tmp_path / "none")


def _front_plane_camera(w: int = 80, h: int = 64):
    """Camera on +z at 0.5 m looking at the origin (world +x right, +y up in the image)."""
    from hairlib.io.scene_types import Camera
    from hairlib.geometry.rigs import intrinsics, look_at

    R, t = look_at((0.0, 0.0, 0.5), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    return Camera(K=intrinsics(w, h, 40.0), R=R, t=t, width=w, height=h)


def _lines(angle: float, z: float, spacing: float = 0.01, half: float = 0.3, points: int = 2) -> list[np.ndarray]:
    """Parallel world lines in the plane Z = z whose image angle is ``angle`` (front camera):
    world direction (sin a, -cos a, 0) projects to image (dx, dy) = (sin a, cos a)."""
    d = np.array([math.sin(angle), -math.cos(angle), 0.0])
    n = np.array([math.cos(angle), math.sin(angle), 0.0])
    s = np.linspace(-half, half, points)[:, None]
    return [o * n + s * d + np.array([0.0, 0.0, z]) for o in np.arange(-half, half + 1e-9, spacing)]


def test_strand_orientation_gt_known_lines():
    from hairlib.io.strandset import StrandSet

    cam = _front_plane_camera()
    depth = np.full((64, 80), 0.5)  # the plane Z = 0 is at z-depth 0.5 in this camera
    a = math.radians(30)
    visible = _lines(a, 0.0)
    hidden = _lines(a + math.pi / 2, -0.05)  # 5 cm behind the depth map: never visible
    st = StrandSet.from_list(visible + hidden)
    ang, coh, cnt = strand_orientation_gt(st.points, st.counts, cam, depth)
    has = np.isfinite(ang)
    assert has.mean() > 0.3 and np.array_equal(has, cnt > 0)
    assert np.degrees(undirected_angle_error(ang[has], a)).max() < 1e-4  # float32 points
    assert np.allclose(coh[has], 1.0)
    # one 2-point strand across the image marks every pixel on its way, not only its midpoint
    one = StrandSet.from_list([np.array([[-0.3, 0.0, 0.0], [0.3, 0.0, 0.0]])])
    ang1, _, _ = strand_orientation_gt(one.points, one.counts, cam, depth)
    assert np.isfinite(ang1).sum() >= 80 and np.allclose(ang1[np.isfinite(ang1)], math.pi / 2)
    # a crossing: where a vertical and a horizontal line meet, the doubled angles cancel
    cross = StrandSet.from_list([np.array([[-0.3, 0.0, 0.0], [0.3, 0.0, 0.0]]), np.array([[0.0, 0.3, 0.0], [0.0, -0.3, 0.0]])])
    _, cc, _ = strand_orientation_gt(cross.points, cross.counts, cam, depth)
    centre = cam.project(np.zeros(3))[0]
    r, c = int(round(centre[1])), int(round(centre[0]))
    assert cc[r, c] < 0.3 and np.nanmedian(cc) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="strand_orientation_gt"):
        strand_orientation_gt(st.points, st.counts[:-1], cam, depth)


def test_regression_guard_synthetic_subject_against_gt_strands(tmp_path: Path):
    """Regression guard, not a target test: Gabor angles vs projected GT strand directions
    (``strand_orientation_gt``) on the hair pixels of a rendered straight-hair subject, bounded just
    above the measured values. Issue #3's target (a median under 10 deg) is measured by
    benchmarks/bench_orientation_synthetic.py (benchmarks/reports/orientation_synthetic.md).

    What limits it (benchmarks/bench_orientation_synthetic.py, 256 px, 4 views): Monte-Carlo
    pixel noise of the sub-pixel strands, not the GT or the filters: straight hair went from
    21.6 deg (old renderer, 16 spp) to 19.0 (stratified sampler + melanin jitter, 16 spp) and
    12.2 at 64 spp (top-50% confidence: 8.0); the GT smoothed over a Gabor-sized window is
    within 1.3 deg of itself, and a converged (256 spp) view reaches 7.5. These two views at
    64 spp measure 10.6 / 6.6 deg: the bounds below hold that, and say that 10 deg is met on the
    confident half only. Wavy and curly subjects are far worse even with lock-coherent waves
    (512 px: 22.3 / 35.2 deg, floors 7.2 / 14.3): benchmarks/reports/orientation_synthetic.md.
    """
    from hairlib.io.images import read_image, read_mask
    from hairlib.io.scene import load_scene
    from hairlib.io.strands import read_strands
    from hairlib.synth.subject import SyntheticSubjectConfig, generate_subject

    cfg = SyntheticSubjectConfig(style="straight", length="medium", parting="left", num_strands=10000,
                                 num_views=2, width=256, height=256, spp=64, seed=0)
    root = generate_subject(tmp_path / "subject", cfg)
    scene = load_scene(root)
    strands = read_strands(scene.gt_strands)
    errs, top, rotated = [], [], []
    for i, name in enumerate(scene.names):
        mask = read_mask(scene.hair_mask_paths[i])
        om = orientation_map(read_image(scene.image_paths[i]), mask=mask)
        depth = np.load(root / "gt" / "depth" / f"{name}.npz")["depth"]
        gt, coherence, _ = strand_orientation_gt(strands.points, strands.counts, scene.cameras[i], depth)
        sel = (mask >= 0.5) & np.isfinite(gt)
        assert sel.sum() > 0.7 * (mask >= 0.5).sum() > 5000  # GT on most hair pixels (78-89% measured)
        err = np.degrees(undirected_angle_error(om.angle[sel], gt[sel]))
        conf = om.confidence[sel]
        errs.append(err)
        top.append(err[conf >= np.median(conf)])
        rotated.append(np.degrees(undirected_angle_error(om.angle[sel], gt[sel] + math.pi / 2)))
    med, med_top = float(np.median(np.concatenate(errs))), float(np.median(np.concatenate(top)))
    print(f"synthetic straight subject: median undirected error {med:.1f} deg on hair pixels, "
          f"{med_top:.1f} deg on the top-50% confidence half")
    assert med < 12.5  # issue target 10 deg: NOT met on all hair pixels at 256 px (measured 10.6 here)
    assert med_top < 8.5 and med_top < med - 2.0  # met on the confident half (6.6), which Stage I weights most
    assert float(np.median(np.concatenate(rotated))) > 70.0
