"""FLAME file loading: a generic_model.pkl written as the original (chumpy shapedirs, sparse J_regressor)."""

from __future__ import annotations

import pickle
import sys
import types

import numpy as np
import pytest
import scipy.sparse as sp
import torch
import trimesh

from hairlib.head.flame_io import load_flame, read_flame_pickle, read_landmark_embedding, read_scalp
from hairlib.head.lbs import HeadLayer
from hairlib.head.loading import load_head_model

V_SUB = 2  # icosphere subdivisions: 162 vertices, 320 faces


def _fake_flame_dict(rng) -> dict:
    mesh = trimesh.creation.icosphere(subdivisions=V_SUB, radius=0.1)
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces, np.uint32)
    V = len(v)
    reg = rng.random((5, V)) * (rng.random((5, V)) < 0.1)
    reg[:, 0] += 1e-3
    reg /= reg.sum(1, keepdims=True)
    w = rng.random((V, 5))
    w /= w.sum(1, keepdims=True)
    kt = np.array([[4294967295, 0, 1, 1, 1], [0, 1, 2, 3, 4]], dtype=np.uint32)
    return {"v_template": v, "f": f, "shapedirs": 1e-3 * rng.normal(size=(V, 3, 12)),
            "posedirs": 1e-3 * rng.normal(size=(V, 3, 36)), "J_regressor": sp.csc_matrix(reg), "weights": w,
            "kintree_table": kt, "bs_style": "lbs", "bs_type": "lrotmin", "J": reg @ v}


def write_fake_flame_pkl(path, d: dict, monkeypatch) -> None:
    """Pickle ``d`` as FLAME does: shapedirs wrapped in a ``chumpy.ch.Ch``, Python-2 era module names."""
    chumpy, ch = types.ModuleType("chumpy"), types.ModuleType("chumpy.ch")

    class Ch:  # the attributes a pickled chumpy array carries
        def __init__(self, x):
            self.x = x
            self._dirty_vars = set()
            self._itr = None

    Ch.__module__, Ch.__qualname__ = "chumpy.ch", "Ch"
    ch.Ch = Ch
    chumpy.ch = ch
    monkeypatch.setitem(sys.modules, "chumpy", chumpy)
    monkeypatch.setitem(sys.modules, "chumpy.ch", ch)
    d = dict(d, shapedirs=Ch(d["shapedirs"]))
    raw = pickle.dumps(d, protocol=2)
    monkeypatch.delitem(sys.modules, "chumpy")
    monkeypatch.delitem(sys.modules, "chumpy.ch")
    # module paths of the Python-2 era numpy/scipy that wrote the original file
    raw = raw.replace(b"numpy._core.multiarray", b"numpy.core.multiarray").replace(b"scipy.sparse._csc", b"scipy.sparse.csc")
    assert b"chumpy.ch\nCh" in raw and b"scipy.sparse.csc\ncsc_matrix" in raw
    path.write_bytes(raw)


def _embedding(rng, n_faces: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    return rng.integers(0, n_faces, n), rng.dirichlet(np.ones(3), n)


@pytest.fixture
def flame_files(tmp_path, rng, monkeypatch):
    d = _fake_flame_dict(rng)
    write_fake_flame_pkl(tmp_path / "generic_model.pkl", d, monkeypatch)
    idx, bary = _embedding(rng, len(d["f"]), 68)
    np.save(tmp_path / "landmark_embedding.npy", {
        "full_lmk_faces_idx": idx[None], "full_lmk_bary_coords": bary[None],
        "static_lmk_faces_idx": idx[17:], "static_lmk_bary_coords": bary[17:]}, allow_pickle=True)
    top = np.flatnonzero((d["v_template"][d["f"]][:, :, 1] > 0.03).all(1))
    used = np.unique(d["f"][top])
    uv = 0.5 + 0.5 * d["v_template"][used][:, [0, 2]] / 0.1
    np.savez(tmp_path / "scalp.npz", scalp_faces=top, scalp_uv=uv)
    return tmp_path, d, idx, bary, top


def test_pickle_loads_every_array(flame_files):
    folder, d, idx, bary, top = flame_files
    arrays = read_flame_pickle(folder / "generic_model.pkl")
    V = len(d["v_template"])
    assert arrays["v_template"].shape == (V, 3) and arrays["f"].shape == (320, 3)
    assert np.allclose(arrays["shapedirs"], d["shapedirs"]) and arrays["shapedirs"].shape == (V, 3, 12)
    assert arrays["posedirs"].shape == (V, 3, 36)
    assert np.allclose(arrays["J_regressor"], d["J_regressor"].toarray()) and arrays["J_regressor"].shape == (5, V)
    assert arrays["weights"].shape == (V, 5) and arrays["kintree_table"].shape == (2, 5)
    assert read_flame_pickle(folder / "generic_model.pkl", num_shape=5)["shapedirs"].shape == (V, 3, 5)


def test_load_head_model_dispatches_pkl(flame_files):
    folder, d, idx, bary, top = flame_files
    model = load_head_model(folder / "generic_model.pkl")
    assert model.kintree_table[0, 0] == -1 and model.num_shape == 12
    assert np.array_equal(model.lmk_faces_idx, idx) and np.allclose(model.lmk_bary_coords, bary)
    assert model.meta["lmk_valid"].all()
    assert np.array_equal(model.scalp_faces, np.sort(top))
    sv, sf, suv = model.scalp_mesh(model.v_template)
    assert np.all((suv >= 0) & (suv <= 1)) and len(sf) == len(top)
    layer = HeadLayer(model, dtype=torch.float64)
    out = layer(torch.zeros(1, 12))[0].numpy()
    assert np.allclose(out, d["v_template"], atol=1e-12)


def test_landmark_variants(tmp_path, rng):
    idx, bary = _embedding(rng, 320, 68)
    # FLAME's static 51-point embedding: the jaw line is absent and marked invalid
    with open(tmp_path / "flame_static_embedding.pkl", "wb") as fh:
        pickle.dump({"lmk_face_idx": idx[17:].astype(np.uint32), "lmk_b_coords": bary[17:]}, fh, protocol=2)
    i51, b51, valid = read_landmark_embedding(tmp_path / "flame_static_embedding.pkl")
    assert i51.shape == (68,) and b51.shape == (68, 3)
    assert np.array_equal(i51[17:], idx[17:]) and not valid[:17].any() and valid[17:].all()
    # 51 static + dynamic contour (79 yaw bins x 17): the frontal row gives the jaw line
    dyn_i = rng.integers(0, 320, (79, 17))
    dyn_b = rng.dirichlet(np.ones(3), (79, 17))
    np.savez(tmp_path / "emb.npz", static_lmk_faces_idx=idx[17:], static_lmk_bary_coords=bary[17:],
             dynamic_lmk_faces_idx=dyn_i, dynamic_lmk_bary_coords=dyn_b)
    i2, b2, v2 = read_landmark_embedding(tmp_path / "emb.npz")
    assert v2.all() and np.array_equal(i2[:17], dyn_i[39]) and np.allclose(b2[:17], dyn_b[39])


def test_scalp_vertex_layout(tmp_path, rng):
    mesh = trimesh.creation.icosphere(subdivisions=1)
    f, V = np.asarray(mesh.faces), len(mesh.vertices)
    vi = np.flatnonzero(mesh.vertices[:, 1] > 0.2)
    np.savez(tmp_path / "s.npz", scalp_vertex_idx=vi, scalp_uv=rng.random((len(vi), 2)))
    sf, uv = read_scalp(tmp_path / "s.npz", f, V)
    assert len(sf) > 0 and np.isin(f[sf], vi).all()
    assert np.isnan(uv[np.setdiff1d(np.arange(V), vi)]).all() and np.isfinite(uv[vi]).all()


def test_bad_files_name_file_and_key(flame_files, monkeypatch):
    folder, d, idx, bary, top = flame_files
    bad = dict(d)
    del bad["posedirs"]
    write_fake_flame_pkl(folder / "nopose.pkl", bad, monkeypatch)
    with pytest.raises(ValueError, match=r"nopose\.pkl.*posedirs"):
        read_flame_pickle(folder / "nopose.pkl")
    bad = dict(d, shapedirs=d["shapedirs"][:10])
    write_fake_flame_pkl(folder / "badshape.pkl", bad, monkeypatch)
    with pytest.raises(ValueError, match=r"badshape\.pkl.*'shapedirs'"):
        read_flame_pickle(folder / "badshape.pkl")
    (folder / "junk.pkl").write_bytes(b"\x80\x02not a pickle")
    with pytest.raises(ValueError, match=r"junk\.pkl.*not a readable"):
        read_flame_pickle(folder / "junk.pkl")
    (folder / "evil.pkl").write_bytes(pickle.dumps({"v_template": types.SimpleNamespace()}))
    with pytest.raises(ValueError, match=r"evil\.pkl.*refusing"):
        read_flame_pickle(folder / "evil.pkl")
    np.savez(folder / "nolmk.npz", foo=np.zeros(3))
    with pytest.raises(ValueError, match=r"nolmk\.npz.*lmk_face_idx"):
        read_landmark_embedding(folder / "nolmk.npz")
    np.savez(folder / "short.npz", lmk_face_idx=idx[:30], lmk_b_coords=bary[:30])
    with pytest.raises(ValueError, match=r"short\.npz.*'lmk_face_idx'.*68 or 51"):
        read_landmark_embedding(folder / "short.npz")
    np.savez(folder / "baduv.npz", scalp_faces=top, scalp_uv=np.full((len(np.unique(d["f"][top])), 2), 2.0))
    with pytest.raises(ValueError, match=r"baduv\.npz.*'scalp_uv'"):
        load_flame(folder / "generic_model.pkl", folder / "landmark_embedding.npy", folder / "baduv.npz")
    np.savez(folder / "noscalp.npz", scalp_uv=np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"noscalp\.npz.*scalp_faces"):
        load_flame(folder / "generic_model.pkl", folder / "landmark_embedding.npy", folder / "noscalp.npz")
    (folder / "landmark_embedding.npy").unlink()
    with pytest.raises(ValueError, match=r"generic_model\.pkl.*landmark embedding"):
        load_head_model(folder / "generic_model.pkl")
