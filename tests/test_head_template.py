"""The procedural template bust in FLAME layout: geometry, landmarks, scalp UV, shape space, I/O."""

from __future__ import annotations


import numpy as np
import pytest
import trimesh

from hairlib.head.loading import load_head_model
from hairlib.head.model import HeadModel
from hairlib.head.template import build_template_head, template_head, uv_signed_areas

# iBUG-68 mirror pairs (subject's right <-> left); self-symmetric points map to themselves
MIRROR = np.array(
    list(range(16, -1, -1)) + list(range(26, 16, -1)) + [27, 28, 29, 30, 35, 34, 33, 32, 31]
    + [45, 44, 43, 42, 47, 46, 39, 38, 37, 36, 41, 40]
    + [54, 53, 52, 51, 50, 49, 48, 59, 58, 57, 56, 55] + [64, 63, 62, 61, 60, 67, 66, 65]
)


@pytest.fixture(scope="module")
def head() -> HeadModel:
    return template_head()


def test_build_deterministic(head):
    """Two builds agree exactly (the build time is measured by benchmarks/bench_hairstyle.py)."""
    again = build_template_head()
    assert np.array_equal(again.v_template, head.v_template) and np.array_equal(again.f, head.f)
    assert np.array_equal(again.lmk_faces_idx, head.lmk_faces_idx)


def test_watertight_outward(head):
    assert 10_000 <= len(head.v_template) <= 30_000
    mesh = trimesh.Trimesh(head.v_template, head.f, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume > 0.005  # positive signed volume: counter-clockwise from outside
    # the outward normal at the top of the head points up, at the nose tip forward
    top = np.argmax(head.v_template[:, 1])
    assert mesh.vertex_normals[top, 1] > 0.9
    assert mesh.vertex_normals[np.argmax(head.v_template[:, 2]), 2] > 0.8


def test_adult_sizes(head):
    v = head.v_template
    lmk = head.landmarks(v)
    above_ears = v[v[:, 1] > 0.035]
    assert 0.145 <= np.ptp(above_ears[:, 0]) <= 0.17  # head width
    brow_band = v[(v[:, 1] > 0.02) & (v[:, 1] < 0.08)]
    assert 0.18 <= np.ptp(brow_band[:, 2]) <= 0.22  # front to back
    assert 0.21 <= v[:, 1].max() - lmk[8, 1] <= 0.25  # chin to crown
    assert 0.36 <= np.ptp(v[:, 0]) <= 0.44  # shoulders
    c = np.asarray(head.meta["head_center"])
    assert np.linalg.norm(c) < 0.03 and 0.12 < head.meta["head_radius"] < 0.3
    head_pts = v[v[:, 1] > lmk[8, 1]]
    assert np.linalg.norm(head_pts - c, axis=1).max() < head.meta["head_radius"]


def test_landmarks_on_face_and_ordered(head):
    v = head.v_template
    lmk = head.landmarks(v)
    assert lmk.shape == (68, 3)
    assert np.all(lmk[:, 2] > head.meta["head_center"][2])
    mesh = trimesh.Trimesh(v, head.f, process=False)
    _, dist, _ = trimesh.proximity.closest_point(mesh, lmk)
    assert dist.max() < 1e-6
    eyes_y, nose_y, mouth_y = lmk[36:48, 1].mean(), lmk[30, 1], lmk[48:68, 1].mean()
    assert eyes_y > nose_y + 0.02 and nose_y > mouth_y + 0.015
    assert lmk[17:27, 1].min() > lmk[36:48, 1].max()  # brows above the eyes
    assert lmk[8, 1] == lmk[:17, 1].min()  # chin is the lowest jaw point
    assert lmk[36, 0] < 0 < lmk[45, 0]  # iBUG 36 is the subject's right eye (x < 0)
    mirrored = lmk[MIRROR] * np.array([-1.0, 1.0, 1.0])
    assert np.abs(mirrored - lmk).max() < 0.003
    assert np.abs(lmk[[27, 28, 29, 30, 33, 51, 57, 62, 66, 8], 0]).max() < 0.002
    bary = head.lmk_bary_coords
    assert np.allclose(bary.sum(1), 1.0) and bary.min() >= 0.0


def test_scalp_region_and_uv(head):
    v, uv = head.v_template, head.scalp_uv
    faces = head.f[head.scalp_faces]
    used = np.unique(faces)
    assert np.isnan(np.delete(uv, used, axis=0)).all() and np.isfinite(uv[used]).all()
    assert uv[used].min() >= 0.0 and uv[used].max() <= 1.0
    areas = uv_signed_areas(uv, faces)
    assert (areas > 0).all(), f"{(areas <= 0).sum()} flipped UV triangles"
    mesh = trimesh.Trimesh(v, head.f, process=False)
    area = mesh.area_faces[head.scalp_faces].sum()
    assert 0.02 < area < 0.08  # m^2: an adult scalp is ~0.04-0.06
    eye_y = head.landmarks(v)[36:48, 1].mean()
    front = v[used][v[used][:, 2] > 0.06]
    assert 0.05 <= front[:, 1].min() - eye_y <= 0.08  # hairline ~6-7 cm above the eyes
    back = v[used][v[used][:, 2] < -0.05]
    assert back[:, 1].min() < eye_y - 0.03  # reaches down to the nape
    sv, sf, suv = head.scalp_mesh(v)
    assert len(sf) == len(faces) and np.allclose(sv[sf], v[faces]) and np.isfinite(suv).all()


def test_shape_space_linear_and_independent(head):
    rng = np.random.default_rng(0)
    b1, b2 = rng.normal(size=head.num_shape), rng.normal(size=4)
    vt = head.v_template
    d1, d2 = head.shaped_vertices(b1) - vt, head.shaped_vertices(b2) - vt
    b12 = b1.copy()
    b12[:4] += b2
    assert np.allclose(head.shaped_vertices(b12) - vt, d1 + d2, atol=1e-12)
    assert np.array_equal(head.shaped_vertices(None), vt)
    assert np.allclose(head.shaped_vertices(2 * b1) - vt, 2 * d1)
    basis = head.shapedirs.reshape(-1, head.num_shape)
    assert np.linalg.matrix_rank(basis, tol=1e-6) == head.num_shape
    per_unit = np.linalg.norm(head.shapedirs, axis=1).max(0)
    assert np.all((per_unit > 0.001) & (per_unit < 0.01))  # a few mm per unit beta
    shaped = trimesh.Trimesh(head.shaped_vertices(3 * np.ones(head.num_shape)), head.f, process=False)
    assert shaped.is_watertight and shaped.volume > 0
    with pytest.raises(ValueError, match="betas"):
        head.shaped_vertices(np.zeros(head.num_shape + 1))
    more = build_template_head(num_shape=16)
    assert np.linalg.matrix_rank(more.shapedirs.reshape(-1, 16), tol=1e-6) == 16


def test_skinning_and_joints(head):
    assert np.allclose(head.J_regressor.sum(1), 1.0) and head.J_regressor.min() >= 0
    assert np.allclose(head.weights.sum(1), 1.0) and head.weights.min() >= 0
    assert head.posedirs.shape == (len(head.v_template), 3, 36) and not head.posedirs.any()
    assert head.kintree_table.tolist() == [[-1, 0, 1, 1, 1], [0, 1, 2, 3, 4]]
    j = head.joints(head.v_template)
    assert j[0, 1] < j[1, 1] < j[2, 1] < j[3, 1]  # root < neck < jaw < eyes (height)
    assert j[3, 0] > 0.02 and j[4, 0] < -0.02 and abs(j[3, 1] - j[4, 1]) < 0.003
    v = head.v_template
    crown, torso = np.argmax(v[:, 1]), np.argmin(v[:, 1])
    assert head.weights[crown, 1] == 1.0 and head.weights[torso, 0] == 1.0
    chin = head.f[head.lmk_faces_idx[8], 0]
    assert head.weights[chin, 2] > 0.5


def test_save_load_roundtrip(head, tmp_path):
    path = tmp_path / "bust.npz"
    head.save(path)
    back = load_head_model(path)
    for key in ("v_template", "f", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table",
                "lmk_faces_idx", "lmk_bary_coords", "scalp_faces"):
        assert np.array_equal(getattr(back, key), getattr(head, key)), key
    assert np.array_equal(np.isnan(back.scalp_uv), np.isnan(head.scalp_uv))
    assert np.allclose(np.nan_to_num(back.scalp_uv), np.nan_to_num(head.scalp_uv))
    assert np.allclose(back.meta["head_center"], head.meta["head_center"]) and back.name == head.name
    kt = head.kintree_table.astype(np.int64).copy()
    kt[0, 0] = 4294967295  # FLAME's uint32 files
    clone = HeadModel(**{k: getattr(head, k) for k in (
        "v_template", "f", "shapedirs", "posedirs", "J_regressor", "weights", "lmk_faces_idx",
        "lmk_bary_coords", "scalp_faces", "scalp_uv")}, kintree_table=kt.astype(np.uint32))
    assert clone.kintree_table[0, 0] == -1


def test_load_errors(head, tmp_path):
    with pytest.raises((ValueError, FileNotFoundError), match=r"generic_model\.pkl"):
        load_head_model(tmp_path / "generic_model.pkl")  # missing file: named
    bad = tmp_path / "bad.npz"
    np.savez(bad, v_template=head.v_template)
    with pytest.raises(ValueError, match=r"bad\.npz.*missing key"):
        load_head_model(bad)
    arrays = {k: getattr(head, k) for k in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights",
                                            "kintree_table", "lmk_faces_idx", "lmk_bary_coords", "scalp_faces", "scalp_uv")}
    wrong = tmp_path / "wrong.npz"
    np.savez(wrong, f=head.f + len(head.v_template), **arrays)
    with pytest.raises(ValueError, match=r"wrong\.npz.*'f'"):
        load_head_model(wrong)
    with pytest.raises(ValueError, match="junk.obj"):
        load_head_model(tmp_path / "junk.obj")
