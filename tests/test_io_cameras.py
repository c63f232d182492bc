"""Projection (de)composition and NeuS/IDR cameras.npz reading/writing."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hairlib.io.cameras import (
    compose_projection,
    decompose_projection,
    normalisation_from_sphere,
    read_cameras_npz,
    write_cameras_npz,
)
from hairlib.io.scene_types import Camera


def random_camera(rng: np.random.Generator, skew: bool = False) -> Camera:
    w, h = int(rng.integers(40, 2000)), int(rng.integers(40, 2000))
    fx = rng.uniform(50, 3000)
    fy = fx * rng.uniform(0.7, 1.4)  # non-square pixels
    K = np.array([[fx, rng.uniform(-20, 20) if skew else 0.0, rng.uniform(0, w)],
                  [0, fy, rng.uniform(0, h)],
                  [0, 0, 1]])
    R = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
    t = rng.uniform(-2, 2, 3)
    return Camera(K=K, R=R, t=t, width=w, height=h)


@pytest.mark.parametrize("skew", [False, True])
def test_decompose_inverts_compose(skew: bool) -> None:
    rng = np.random.default_rng(1 + skew)
    for _ in range(50):
        cam = random_camera(rng, skew)
        W = compose_projection(cam.K, cam.R, cam.t)
        assert W.shape == (4, 4) and np.allclose(W[3], [0, 0, 0, 1])
        lam = rng.uniform(0.01, 100) * rng.choice([-1.0, 1.0])  # P is only defined up to scale
        K, R, t = decompose_projection(lam * W[:3])
        np.testing.assert_allclose(K, cam.K, rtol=1e-9, atol=1e-7)
        np.testing.assert_allclose(R, cam.R, atol=1e-9)
        np.testing.assert_allclose(t, cam.t, atol=1e-9)
        assert K[0, 0] > 0 and K[1, 1] > 0 and K[2, 2] == 1.0
        assert np.isclose(np.linalg.det(R), 1.0)
        # a point in front of the camera lands on the pixel K (R X + t) / z
        x_cam = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0.5, 3)])
        X = cam.R.T @ (x_cam - cam.t)
        expected = (cam.K @ x_cam)[:2] / x_cam[2]
        uv, z = Camera(K, R, t, cam.width, cam.height).project(X)
        np.testing.assert_allclose(uv, expected, atol=1e-6)
        assert np.isclose(z, x_cam[2])


def look_from_plus_x(K: np.ndarray) -> Camera:
    """Camera at (1, 0, 0) m looking at the origin, world y up (image y down)."""
    R = np.array([[0.0, 0.0, -1.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]])
    C = np.array([1.0, 0.0, 0.0])
    return Camera(K=K, R=R, t=-R @ C, width=80, height=60)


def test_rotated_camera_known_pixel(tmp_path) -> None:
    K = np.array([[500.0, 0, 40.0], [0, 600.0, 30.0], [0, 0, 1]])
    cam = look_from_plus_x(K)
    assert np.isclose(np.linalg.det(cam.R), 1.0)
    np.testing.assert_allclose(cam.center, [1, 0, 0])
    # X 1 m in front; 2 cm up (-> up in image = smaller v); 3 cm to -z (-> camera right)
    X = np.array([0.0, 0.02, -0.03])
    uv, z = cam.project(X)
    np.testing.assert_allclose(uv, [500 * 0.03 + 40, 600 * -0.02 + 30], atol=1e-9)
    assert np.isclose(z, 1.0)
    write_cameras_npz(tmp_path / "cameras.npz", [cam], None)
    (back,), S = read_cameras_npz(tmp_path / "cameras.npz", 1, None)
    np.testing.assert_allclose(back.project(X)[0], [55.0, 18.0], atol=1e-9)
    assert (back.width, back.height) == (80, 60)
    np.testing.assert_allclose(S, np.eye(4))


def test_npz_round_trip_and_convenience_keys(tmp_path) -> None:
    rng = np.random.default_rng(7)
    cams = [random_camera(rng) for _ in range(4)]
    S = normalisation_from_sphere(np.array([0.01, 1.6, -0.02]), 0.25)
    np.testing.assert_allclose(S @ [1, 0, 0, 1], [0.26, 1.6, -0.02, 1])
    p = tmp_path / "cameras.npz"
    write_cameras_npz(p, cams, S)
    with np.load(p) as z:
        np.testing.assert_allclose(z["camera_mat_2"], cams[2].K)
        np.testing.assert_allclose(z["R_3"], cams[3].R)
        np.testing.assert_allclose(z["t_1"], cams[1].t)
        np.testing.assert_allclose(z["scale_mat_0"], S)
    sizes = [(c.width, c.height) for c in cams]
    back, S2 = read_cameras_npz(p, None, sizes)
    assert len(back) == 4
    np.testing.assert_allclose(S2, S)
    for a, b in zip(cams, back):
        np.testing.assert_allclose(b.P / b.P[2, 3], a.P / a.P[2, 3], rtol=1e-9, atol=1e-9)
        assert (b.width, b.height) == (a.width, a.height)


def _write(p, **arrays) -> None:
    with open(p, "wb") as f:
        np.savez(f, **arrays)


def _base(n: int = 3) -> dict:
    rng = np.random.default_rng(3)
    out = {}
    for i in range(n):
        c = random_camera(rng)
        out[f"world_mat_{i}"] = compose_projection(c.K, c.R, c.t)
        out[f"scale_mat_{i}"] = normalisation_from_sphere(np.zeros(3), 0.3)
    return out


def _singular() -> dict:
    d = _base()
    d["world_mat_1"][2, :3] = d["world_mat_1"][0, :3]  # rank-deficient left block
    return d


def _nan() -> dict:
    d = _base()
    d["world_mat_2"][0, 1] = np.nan
    return d


def _bad_scale() -> dict:
    d = _base()
    d["scale_mat_2"] = normalisation_from_sphere(np.zeros(3), 0.31)
    return d


def _missing_scale() -> dict:
    d = _base()
    del d["scale_mat_1"]
    return d


def _bad_last_row() -> dict:
    d = _base()
    d["world_mat_0"][3, 0] = 0.5
    return d


def _missing_view() -> dict:
    d = _base()
    del d["world_mat_1"]
    return d


@pytest.mark.parametrize(
    "make, num_views, words",
    [
        (_missing_view, 3, ["world_mat_1", "missing"]),
        (_base, 2, ["world_mat_2", "extra"]),
        (_nan, 3, ["world_mat_2", "non-finite"]),
        (_singular, 3, ["world_mat_1", "singular"]),
        (_bad_scale, 3, ["scale_mat_2", "inconsistent"]),
        (_missing_scale, 3, ["scale_mat_1", "missing"]),
        (_bad_last_row, 3, ["world_mat_0", "last row"]),
    ],
)
def test_npz_errors_name_file_and_key(tmp_path, make, num_views, words) -> None:
    p = tmp_path / "cams_bad.npz"
    _write(p, **make())
    with pytest.raises(ValueError) as e:
        read_cameras_npz(p, num_views, (64, 48))
    msg = str(e.value)
    assert "cams_bad.npz" in msg
    for w in words:
        assert w in msg, msg


def test_gap_in_numbering_and_missing_sizes(tmp_path) -> None:
    d = _base(4)
    del d["world_mat_2"]
    p = tmp_path / "gap.npz"
    _write(p, **d)
    with pytest.raises(ValueError, match=r"gap\.npz.*world_mat_2"):
        read_cameras_npz(p, None, (64, 48))
    _write(p, **_base(2))
    with pytest.raises(ValueError, match=r"gap\.npz.*image_size_0"):
        read_cameras_npz(p, None, None)


def test_decompose_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="singular"):
        decompose_projection(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="shape"):
        decompose_projection(np.eye(3))
    with pytest.raises(ValueError, match="radius"):
        normalisation_from_sphere(np.zeros(3), -1.0)
