"""hairlib.geometry: camera batch vs numpy Camera, rigs, Sim(3) / Umeyama, rays, near/far, orbits.

Known answers built in the test: a rotated camera, a known similarity, a sphere of known radius.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from hairlib.geometry.cameras import CameraBatch
from hairlib.geometry.rays import bounding_sphere, near_far_sphere, pixel_rays
from hairlib.geometry.rigs import (camera_azimuths, distance_for_sphere, intrinsics, look_at, look_at_rig,
                                   orbit_direction, orbit_target)
from hairlib.geometry.similarity import Sim3, align_cameras, umeyama, umeyama_torch
from hairlib.io.cameras import normalisation_from_sphere
from hairlib.io.scene_types import Camera


def _random_cameras(rng: np.random.Generator, n: int) -> list[Camera]:
    cams = []
    for _ in range(n):
        R = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
        f = rng.uniform(200, 900)
        w, h = int(rng.integers(64, 640)), int(rng.integers(64, 480))
        K = np.array([[f, rng.uniform(-2, 2), rng.uniform(0, w)], [0, f * rng.uniform(0.9, 1.1), rng.uniform(0, h)],
                      [0, 0, 1.0]])
        cams.append(Camera(K, R, rng.normal(size=3) + [0, 0, 3.0], w, h))
    return cams


def test_camera_batch_agrees_with_numpy_camera(rng):
    """CameraBatch.project and io.scene_types.Camera.project: same pixels and depths (1e-6 relative)."""
    cams = _random_cameras(rng, 6)
    X = rng.normal(size=(50, 3))
    batch = CameraBatch.from_cameras(cams, dtype=torch.float64)
    uv_t, z_t = batch.project(torch.as_tensor(X))
    for i, c in enumerate(cams):
        uv, z = c.project(X)
        front = np.abs(z) > 1e-3
        np.testing.assert_allclose(uv_t[i].numpy()[front], uv[front], rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(z_t[i].numpy(), z, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(batch.centers.numpy(), np.stack([c.center for c in cams]), rtol=1e-9, atol=1e-12)
    # and in float32 on the default device, to float32 precision
    uv32, _ = CameraBatch.from_cameras(cams).project(torch.as_tensor(X, dtype=torch.float32))
    ok = np.abs(z_t.numpy()) > 0.1
    np.testing.assert_allclose(uv32.numpy()[ok], uv_t.numpy()[ok], rtol=1e-4, atol=1e-2)


def test_rotated_camera_reprojects_to_the_expected_pixel():
    """A camera at (0, 0, 2) looking at the origin, rolled 90 deg about its optical axis: a point
    0.1 along world +x, which appears to the image right of centre unrolled, moves to straight
    below the centre (OpenCV: v grows downwards), at f * 0.1 / 2 pixels."""
    K = intrinsics(101, 81, 60.0)
    f, cx, cy = K[0, 0], K[0, 2], K[1, 2]
    R, t = look_at((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    cam = Camera(K, R, t, 101, 81)
    # looking down -z from +z with +y up: world +x is the camera's +x (image right)
    uv, z = cam.project(np.array([[0.1, 0.0, 0.0]]))
    np.testing.assert_allclose(uv[0], [cx + f * 0.05, cy], atol=1e-9)
    assert np.isclose(z[0], 2.0)
    roll = Rotation.from_euler("z", 90, degrees=True).as_matrix()  # about the camera's optical axis
    rolled = Camera(K, roll @ R, roll @ t, 101, 81)
    uv_r, z_r = rolled.project(np.array([[0.1, 0.0, 0.0]]))
    # camera (0.1, 0, 2) rotated +90 deg about camera z is (0, 0.1, 2): below the centre
    np.testing.assert_allclose(uv_r[0], [cx, cy + f * 0.05], atol=1e-9)
    uv_b, z_b = CameraBatch.from_cameras([rolled], dtype=torch.float64).project(torch.tensor([[0.1, 0.0, 0.0]],
                                                                                              dtype=torch.float64))
    np.testing.assert_allclose(uv_b[0, 0].numpy(), uv_r[0], atol=1e-9)
    assert np.isclose(float(z_b[0, 0]), 2.0) and np.isclose(z_r[0], 2.0)


def test_look_at_rig_and_orbit_helpers():
    target = np.array([0.1, -0.2, 0.3])
    dirs = [(a, 10.0) for a in (0.0, 60.0, 120.0, 180.0, 240.0, 300.0)]
    K = intrinsics(128, 96, 40.0)
    cams = look_at_rig(dirs, target, 0.8, K, 128, 96)
    for (az, el), c in zip(dirs, cams):
        np.testing.assert_allclose(c.center, target + 0.8 * orbit_direction(az, el), atol=1e-12)
        uv, z = c.project(target)
        np.testing.assert_allclose(uv, [63.5, 47.5], atol=1e-9)
        assert np.isclose(z, 0.8)
    np.testing.assert_allclose(orbit_target(cams), target, atol=1e-9)
    az = camera_azimuths(cams)
    d = (az - az[0] + 180.0) % 360.0 - 180.0
    # an orbit about +y seen from above (up = +y) runs counter-clockwise with increasing azimuth
    np.testing.assert_allclose(np.abs(d), [0, 60, 120, 180, 120, 60], atol=1e-6)
    np.testing.assert_allclose(orbit_direction(90.0, 0.0), [1.0, 0.0, 0.0], atol=1e-15)
    d_s = distance_for_sphere(0.2, 256, 192, 30.0, fill=0.9)
    f = intrinsics(256, 192, 30.0)[1, 1]
    assert np.isclose(math.tan(math.asin(0.2 / d_s)) * f, 0.45 * 192, rtol=1e-9)
    with pytest.raises(ValueError, match="geometry/rigs.py look_at: center and target coincide"):
        look_at(target, target)


def test_umeyama_recovers_a_known_sim3(rng):
    X = rng.normal(size=(40, 3))
    true = Sim3(2.5, Rotation.from_rotvec([0.4, -0.9, 1.2]).as_matrix(), np.array([1.0, -2.0, 0.5]))
    est = umeyama(X, true.apply(X))
    assert np.isclose(est.s, 2.5) and np.allclose(est.R, true.R) and np.allclose(est.t, true.t)
    # a reflection is never returned: mirrored data still gives det R = +1
    mirrored = umeyama(X, X * [-1.0, 1.0, 1.0])
    assert np.isclose(np.linalg.det(mirrored.R), 1.0)
    # torch version, weighted and differentiable
    Xt = torch.tensor(X, requires_grad=True)
    est_t = umeyama_torch(Xt, torch.as_tensor(true.apply(X)), torch.rand(40, dtype=torch.float64) + 0.1)
    assert np.isclose(float(est_t.s.detach()), 2.5) and torch.allclose(est_t.R, torch.as_tensor(true.R))
    assert torch.allclose(est_t.t, torch.as_tensor(true.t))
    est_t.s.backward()
    assert Xt.grad is not None and torch.isfinite(Xt.grad).all()
    with pytest.raises(ValueError, match="umeyama"):
        umeyama(X[:2], X[:2])


def test_sim3_apply_inverse_compose_matrix(rng):
    a = Sim3(0.7, Rotation.random(random_state=1).as_matrix(), rng.normal(size=3))
    b = Sim3(3.0, Rotation.random(random_state=2).as_matrix(), rng.normal(size=3))
    X = rng.normal(size=(10, 3))
    np.testing.assert_allclose(a.inverse().apply(a.apply(X)), X, atol=1e-12)
    np.testing.assert_allclose(a.compose(b).apply(X), a.apply(b.apply(X)), atol=1e-12)
    M = a.compose(b).matrix()
    np.testing.assert_allclose((np.c_[X, np.ones(10)] @ M.T)[:, :3], a.apply(b.apply(X)), atol=1e-12)
    back = Sim3.from_matrix(M)
    assert np.isclose(back.s, 2.1) and np.allclose(back.R, a.R @ b.R)
    # the same code on torch tensors
    at = Sim3(torch.tensor(0.7, dtype=torch.float64), torch.as_tensor(a.R), torch.as_tensor(a.t))
    np.testing.assert_allclose(at.inverse().apply(at.apply(torch.as_tensor(X))).numpy(), X, atol=1e-12)
    np.testing.assert_allclose(at.apply(torch.as_tensor(X)).numpy(), a.apply(X), atol=1e-12)


def test_align_cameras_recovers_the_similarity(rng):
    cams = look_at_rig([(a, 5.0) for a in range(0, 360, 45)], np.zeros(3), 0.7, intrinsics(64, 64, 40.0), 64, 64)
    sim = Sim3(0.3, Rotation.random(random_state=3).as_matrix(), np.array([0.2, 0.1, -1.0]))
    inv = sim.inverse()
    # the same cameras in another world, X' = sim^-1(X): centres mapped, rotations R' = R R_sim
    moved = []
    for c in cams:
        C2 = inv.apply(c.center)
        R2 = c.R @ sim.R
        moved.append(Camera(c.K, R2, -R2 @ C2, 64, 64))
    est, err = align_cameras(moved, cams)
    assert np.isclose(est.s, sim.s) and np.allclose(est.R, sim.R) and np.allclose(est.t, sim.t)
    assert err["centre_error_max"] < 1e-9 and err["rotation_error_median_deg"] < 1e-6


def test_pixel_rays_pass_through_projected_points(rng):
    cams = _random_cameras(rng, 4)
    batch = CameraBatch.from_cameras(cams, dtype=torch.float64)
    X = torch.as_tensor(rng.normal(size=(30, 3)) * 0.3)
    uv, z = batch.project(X)
    view = torch.arange(4).repeat_interleave(30)
    o, d = pixel_rays(batch, view, uv.reshape(-1, 2))
    Xr = X.repeat(4, 1)
    s = ((Xr - o) * d).sum(-1)  # distance along the ray to the point
    np.testing.assert_allclose((o + s[:, None] * d).numpy(), Xr.numpy(), atol=1e-9)
    np.testing.assert_allclose(d.norm(dim=-1).numpy(), 1.0, atol=1e-12)
    assert torch.all((s > 0) == (z.reshape(-1) > 0))
    # unproject is the inverse of project
    np.testing.assert_allclose(batch.unproject(uv, z).numpy(), X.expand(4, -1, -1).numpy(), atol=1e-9)


def test_near_far_on_a_known_sphere():
    centre, r = np.array([0.5, -0.2, 1.0]), 0.25
    c_t, r_t = bounding_sphere(normalisation_from_sphere(centre, r))
    assert np.allclose(c_t.numpy(), centre, atol=1e-6) and math.isclose(r_t, r, rel_tol=1e-12)
    o = torch.tensor([[0.5, -0.2, 3.0], [0.5, 0.1, 3.0], [0.5, -0.2, 1.0], [2.0, 2.0, 2.0]], dtype=torch.float64)
    d = torch.tensor([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]], dtype=torch.float64)
    near, far, hit = near_far_sphere(o, d, torch.as_tensor(centre), r)
    # through the centre from 2 away: [1.75, 2.25]; 0.3 off-axis (> r): a miss; from the centre: [0, 0.25]
    np.testing.assert_allclose(near[[0, 2]].numpy(), [1.75, 0.0], atol=1e-12)
    np.testing.assert_allclose(far[[0, 2]].numpy(), [2.25, 0.25], atol=1e-12)
    assert hit.tolist() == [True, False, True, False]
    # a chord 0.15 off-axis: half length sqrt(r^2 - 0.15^2) = 0.2 about the closest point at 2.0
    o2 = torch.tensor([[0.65, -0.2, 3.0]], dtype=torch.float64)
    n2, f2, h2 = near_far_sphere(o2, d[:1], torch.as_tensor(centre), r)
    assert bool(h2[0]) and np.isclose(float(n2[0]), 1.8) and np.isclose(float(f2[0]), 2.2)
