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
    preprocess_grey, save_orientation, undirected_angle_error,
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
    with pytest.raises(ValueError, match="OrientationConfig.kernel_size"):
        orientation_map(np.zeros((8, 8), np.float32), OrientationConfig(kernel_size=16))
    with pytest.raises(ValueError, match="OrientationConfig.method"):
        OrientationConfig(method="gpu").validate()  # type: ignore[arg-type]


def test_compute_orientation_dir(tmp_path: Path):
    scene = tmp_path / "scene"
    (scene / "images").mkdir(parents=True)
    (scene / "masks" / "hair").mkdir(parents=True)
    for i, a in enumerate((0.2, 1.3)):
        g = (grating(a, 40, 56) * 255).astype(np.uint8)
        cv2.imwrite(str(scene / "images" / f"{i:03d}.png"), np.repeat(g[:, :, None], 3, axis=2))
        m = np.zeros((40, 56), np.uint8)
        m[5:35, 10:50] = 255
        cv2.imwrite(str(scene / "masks" / "hair" / f"{i:03d}.png"), m)
    out = tmp_path / "orient"
    compute_orientation_dir(scene, out)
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
        compute_orientation_dir(scene, out)
    with pytest.raises(ValueError, match="missing images folder"):
        compute_orientation_dir(tmp_path / "nowhere", out)


def _gt_angle_map(strands, cam, depth: np.ndarray, tol: float = 0.004) -> np.ndarray:
    """(H, W) angle of the nearest visible GT segment per pixel (NaN where none): segment
    midpoints projected with Camera.project, kept when within ``tol`` metres of gt depth."""
    pts = strands.points.astype(np.float64)
    ok = np.ones(len(pts) - 1, bool)
    ok[np.cumsum(strands.counts)[:-1] - 1] = False  # no segment across two strands
    p0, p1 = pts[:-1][ok], pts[1:][ok]
    (uv0, _), (uv1, _) = cam.project(p0), cam.project(p1)
    d = uv1 - uv0
    keep = np.hypot(d[:, 0], d[:, 1]) > 1e-6
    uv, z = cam.project(0.5 * (p0[keep] + p1[keep]))
    ang = direction_to_angle(d[keep])
    H, W = depth.shape
    col, row = np.round(uv[:, 0]).astype(np.int64), np.round(uv[:, 1]).astype(np.int64)
    inside = (z > 0) & (col >= 0) & (col < W) & (row >= 0) & (row < H)
    col, row, z, ang = col[inside], row[inside], z[inside], ang[inside]
    vis = np.abs(z - depth[row, col]) < tol
    pix, z, ang = (row * W + col)[vis], z[vis], ang[vis]
    order = np.lexsort((z, pix))
    pix, ang = pix[order], ang[order]
    first = np.r_[True, pix[1:] != pix[:-1]]
    out = np.full(H * W, np.nan)
    out[pix[first]] = ang[first]
    return out.reshape(H, W)


def test_synthetic_subject_against_gt_strands(tmp_path: Path):
    """Gabor angles vs projected GT strand directions on hair pixels of a rendered subject.

    Paper-quality target: median < 10 deg. Measured with the current renderer (Monte-Carlo
    speckle, sub-pixel strands): 26 deg at 256 px spp 8 (this test), ~20 deg at spp 16 and
    18-20 deg at 512 px, so the hard bound here is 35 deg (random orientations give 45 deg) and
    a 90-degree-rotated GT must be far worse; see the issue #3 report.
    """
    from hairlib.synth.subject import SyntheticSubjectConfig, generate_subject
    from hairlib.io.images import read_image, read_mask
    from hairlib.io.scene import load_scene
    from hairlib.io.strands import read_strands

    cfg = SyntheticSubjectConfig(style="straight", length="medium", parting="left", num_strands=10000,
                                 num_views=2, width=256, height=256, spp=8, seed=0)
    root = generate_subject(tmp_path / "subject", cfg)
    scene = load_scene(root)
    strands = read_strands(scene.gt_strands)
    errs, rotated = [], []
    for i, name in enumerate(scene.names):
        mask = read_mask(scene.hair_mask_paths[i])
        om = orientation_map(read_image(scene.image_paths[i]), mask=mask)
        gt = _gt_angle_map(strands, scene.cameras[i], np.load(root / "gt" / "depth" / f"{name}.npz")["depth"])
        sel = (mask >= 0.5) & np.isfinite(gt)
        assert sel.sum() > 1000
        errs.append(np.degrees(undirected_angle_error(om.angle[sel], gt[sel])))
        rotated.append(np.degrees(undirected_angle_error(om.angle[sel], gt[sel] + math.pi / 2)))
    med = float(np.median(np.concatenate(errs)))
    print(f"synthetic subject: median undirected error {med:.1f} deg on hair pixels with GT")
    assert med < 35.0
    assert float(np.median(np.concatenate(rotated))) > 50.0
