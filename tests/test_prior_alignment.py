"""TBN alignment of strands to the scalp, and the strand augmentations."""

from __future__ import annotations

import numpy as np
import pytest

from hairlib.head.template import template_head
from hairlib.prior import augment as A
from hairlib.prior.alignment import align_strands, scalp_frames, unalign_strands


@pytest.fixture(scope="module")
def head():
    return template_head()


@pytest.fixture(scope="module")
def frames(head):
    return scalp_frames(head)


def _strands_on_scalp(head, frames, n: int, rng) -> np.ndarray:
    rows = rng.choice(len(frames.face_ids), n, replace=False)
    bary = rng.dirichlet(np.ones(3), n)
    roots = np.einsum("nk,nkc->nc", bary, frames.triangles[rows]) + 1e-4 * frames.normals[rows]
    t = np.linspace(0, 0.2, 30)[None, :, None]
    return roots[:, None, :] + t * rng.normal(size=(n, 1, 3)), frames.face_ids[rows]


def test_frames_orthonormal_right_handed_and_tangent_follows_u(head, frames):
    t, b, n = frames.tangents, frames.bitangents, frames.normals
    for v in (t, b, n):
        assert np.allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-9)
    assert np.abs(np.sum(t * b, 1)).max() < 1e-9 and np.abs(np.sum(t * n, 1)).max() < 1e-9
    assert np.allclose(np.linalg.det(frames.rotations), 1.0, atol=1e-9)
    assert np.allclose(np.cross(t, b), n, atol=1e-9)
    # normals point outwards (away from the cranium centre) on the whole scalp
    assert np.mean(np.sum(n * (frames.centroids - head.meta["head_center"]), 1) > 0) > 0.99
    # moving along +t on a face increases u and leaves v unchanged (dP/du direction)
    faces = head.f[head.scalp_faces]
    tri_uv = head.scalp_uv[faces]
    for i in range(0, len(faces), max(1, len(faces) // 50)):
        p = frames.triangles[i]
        m = np.stack([p[1] - p[0], p[2] - p[0]], 1)  # 3x2: barycentric step -> 3D step
        duv = np.stack([tri_uv[i, 1] - tri_uv[i, 0], tri_uv[i, 2] - tri_uv[i, 0]], 1)  # 2x2
        step, *_ = np.linalg.lstsq(m, 1e-4 * t[i], rcond=None)
        du, dv = duv @ step
        assert du > 0 and abs(dv) < 1e-6 * max(1.0, abs(du) * 1e6) and abs(dv) < 0.05 * du


def test_align_round_trip_exact_and_roots_at_origin(head, frames, rng):
    strands, true_faces = _strands_on_scalp(head, frames, 40, rng)
    local, face_idx, roots = align_strands(strands, frames)
    assert local.shape == strands.shape and np.all(local[:, 0] == 0.0)
    assert np.array_equal(face_idx, true_faces)  # the root lies on (0.1 mm above) its face
    assert np.allclose(roots, strands[:, 0])
    back = unalign_strands(local, frames, roots, face_idx)
    assert np.abs(back - strands).max() < 1e-12
    back2 = unalign_strands(local, frames, roots)  # faces looked up from the roots
    assert np.abs(back2 - strands).max() < 1e-12
    # distances are preserved (rigid transform), and a strand along +normal maps to +z
    assert np.allclose(np.linalg.norm(local[:, -1], axis=1), np.linalg.norm(strands[:, -1] - strands[:, 0], axis=1))
    rows = frames.rows(face_idx)
    up = roots[:, None, :] + np.linspace(0, 0.05, 5)[None, :, None] * frames.normals[rows][:, None, :]
    loc_up, _, _ = align_strands(up, frames)
    assert np.allclose(loc_up[:, -1], [0.0, 0.0, 0.05], atol=1e-12)


def test_alignment_rejects_bad_input(frames):
    with pytest.raises(ValueError, match="alignment.py.*\\(N, L, 3\\)"):
        align_strands(np.zeros((4, 3)), frames)
    with pytest.raises(ValueError, match="not a scalp face"):
        frames.rows(np.array([-1]))
    with pytest.raises(ValueError, match="roots for"):
        unalign_strands(np.zeros((2, 5, 3)), frames, np.zeros((3, 3)))


def _wavy(n: int = 6, l: int = 100) -> np.ndarray:
    s = np.linspace(0, 0.25, l)
    base = np.stack([0.01 * np.sin(40 * s), 0.005 * np.cos(25 * s), s], 1)
    return np.stack([base * (1 + 0.1 * i) for i in range(n)])


def test_augmentations_keep_root_and_points(rng):
    x = _wavy()
    x -= x[:, :1]
    cfg = A.AugmentConfig(p_flip=1, p_stretch=1, p_rotate=1, p_curl=1, p_cut=1)
    for out in (A.augment_strands(x, rng, cfg), A.augment_hairstyle(x, rng, cfg), A.flip(x),
                A.stretch(x, 1.2), A.rotate_about_normal(x, 0.7), A.add_curliness(x, 0.005, 0.02), A.cut(x, 0.5)):
        assert out.shape == x.shape and np.abs(out[:, 0]).max() < 1e-12 and np.all(np.isfinite(out))
    assert np.array_equal(A.flip(A.flip(x)), x)
    assert np.allclose(A.flip(x)[..., 1], -x[..., 1]) and np.array_equal(A.flip(x)[..., [0, 2]], x[..., [0, 2]])
    L0 = A.arc_length(x)[:, -1]
    assert np.allclose(A.arc_length(A.cut(x, 0.5))[:, -1], 0.5 * L0, rtol=1e-3)
    rot = A.rotate_about_normal(x, np.pi / 2)
    assert np.allclose(rot[..., 0], -x[..., 1]) and np.allclose(rot[..., 2], x[..., 2])
    chord = np.linalg.norm(A.stretch(x, 1.2)[:, -1], axis=1)
    assert np.allclose(chord, 1.2 * np.linalg.norm(x[:, -1], axis=1), rtol=0.02)
    curled = A.add_curliness(x, 0.006, 0.02)
    assert A.arc_length(curled)[0, -1] > 1.3 * L0[0]  # a helix adds arc length
    # per hairstyle: one shared draw, never flipped or rotated
    hs = A.augment_hairstyle(np.repeat(x[:1], 4, 0), np.random.default_rng(3), A.AugmentConfig(p_flip=1, p_rotate=1, p_stretch=0, p_curl=0, p_cut=0))
    assert np.allclose(hs, x[:1])
    hs = A.augment_hairstyle(np.repeat(x[:1], 4, 0), np.random.default_rng(3), cfg)
    assert np.allclose(hs[0], hs[3]) and not np.allclose(hs[0], x[0])
    # seeded
    assert np.array_equal(A.augment_strands(x, np.random.default_rng(5)), A.augment_strands(x, np.random.default_rng(5)))
    with pytest.raises(ValueError, match="p_flip"):
        A.augment_strands(x, rng, A.AugmentConfig(p_flip=2.0))
