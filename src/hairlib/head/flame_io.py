"""Load a real FLAME model (``generic_model.pkl``), its landmark embedding and a scalp region.

FLAME (https://flame.is.tue.mpg.de) is licensed and cannot be shipped; pointing the config at
the user's files gives a :class:`~hairlib.head.model.HeadModel` used exactly like the template.

Files and their expected layout:

``generic_model.pkl`` (FLAME 2017/2019/2020/2023): a Python-2 pickle (read with
    ``encoding="latin1"``) of a dict with ``v_template`` (5023, 3) metres, ``f`` (9976, 3),
    ``shapedirs`` (5023, 3, 300 + 100): a *chumpy* ``Ch`` array in the original (300 shape
    then 100 expression components; only the shape part is used), ``posedirs`` (5023, 3, 36),
    ``J_regressor`` (5, 5023) scipy sparse (CSC), ``weights`` (5023, 5), ``kintree_table``
    (2, 5) uint32 (root parent 4294967295). chumpy need not be installed: a restricted
    unpickler maps ``chumpy.*`` classes to :class:`_ChShim` (keeps the array ``x``) and
    scipy sparse classes to :class:`_SparseShim` (rebuilt as a dense array, whatever scipy
    version wrote them); only numpy, scipy.sparse, chumpy and a few builtins may be named.

Landmark embedding (``.npy`` holding a pickled dict, ``.pkl`` or ``.npz``), one of:
    * ``full_lmk_faces_idx`` (1, 68) / ``full_lmk_bary_coords`` (1, 68, 3): all 68 iBUG
      points (DECA's ``landmark_embedding.npy``); used when present;
    * ``lmk_face_idx`` / ``lmk_b_coords`` (FLAME's ``flame_static_embedding.pkl``), or
      ``static_lmk_faces_idx`` / ``static_lmk_bary_coords``: 68 points, or the 51 points
      17..67 without the jaw line (most FLAME releases). With 51 points the jaw line (0..16)
      is taken from the yaw-0 row of ``dynamic_lmk_faces_idx`` (79, 17) /
      ``dynamic_lmk_bary_coords`` (79, 17, 3) when the file has it; otherwise those 17
      points are placeholders and ``meta["lmk_valid"]`` (68,) bool marks them False, so
      the fit ignores them.

Scalp region (``.npz``), one of:
    * ``scalp_faces`` (Fs,) indices into ``f`` and ``scalp_uv`` either (V, 2) per model
      vertex (NaN off the scalp) or (Vs, 2) for the sorted unique vertices of those faces;
    * ``scalp_vertex_idx`` (Vs,) vertex indices and ``scalp_uv`` (Vs, 2): the scalp faces
      are the faces whose three vertices are all in the set (the form in which the Neural
      Haircut code keeps FLAME's scalp: vertex ids of the hair-growing region plus a UV
      unwrap of it).
    UV must lie in [0, 1]^2.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path

import numpy as np

from hairlib.head.model import NUM_LANDMARKS, HeadModel

_FLAME_KEYS = ("v_template", "f", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table")
FLAME_NUM_SHAPE = 300  # FLAME's shapedirs: 300 shape components, then 100 expression ones
_SAFE_BUILTINS = {"set", "frozenset", "dict", "list", "tuple", "object", "slice", "complex", "bytearray",
                  "int", "float", "str", "bytes", "bool"}
YAW0_ROW = 39  # dynamic contour rows are yaw -39..39 degrees; row 39 is the frontal face


class _ChShim:
    """Stand-in for ``chumpy.ch.Ch`` (and any chumpy class): keeps the wrapped array ``x``."""

    def __init__(self, *args, **kwargs) -> None:
        self.__dict__["_args"] = args

    def __setstate__(self, state) -> None:
        if isinstance(state, tuple) and len(state) == 2 and isinstance(state[1], dict):  # (state, slotstate)
            state = {**(state[0] or {}), **state[1]}
        if isinstance(state, dict):
            self.__dict__.update(state)
        else:
            self.__dict__["_state"] = state

    def array(self) -> np.ndarray:
        for cand in (self.__dict__.get("x"), *(self.__dict__.get("_args") or ())):
            if cand is not None:
                a = cand.array() if isinstance(cand, _ChShim) else np.asarray(cand)
                if a.dtype != object:
                    return a
        raise ValueError("chumpy object without an array 'x'")


class _SparseShim:
    """Stand-in for scipy sparse matrices of any scipy version: rebuilt as a dense array."""

    kind = "csc"

    def __init__(self, *args, **kwargs) -> None:
        pass

    def __setstate__(self, state) -> None:
        self.__dict__.update(state if isinstance(state, dict) else {})

    def toarray(self) -> np.ndarray:
        d = self.__dict__
        shape = tuple(int(s) for s in (d.get("_shape") or d.get("shape")))
        data = np.asarray(d["data"], dtype=np.float64)
        out = np.zeros(shape, dtype=np.float64)
        if self.kind in ("csc", "csr"):
            indptr, indices = np.asarray(d["indptr"], np.int64), np.asarray(d["indices"], np.int64)
            outer = np.repeat(np.arange(len(indptr) - 1), np.diff(indptr))
            rows, cols = (indices, outer) if self.kind == "csc" else (outer, indices)
        elif self.kind == "coo":
            rows, cols = np.asarray(d["row"], np.int64), np.asarray(d["col"], np.int64)
            if "coords" in d:
                rows, cols = (np.asarray(c, np.int64) for c in d["coords"])
        else:
            raise ValueError(f"unsupported scipy sparse format {self.kind!r}")
        np.add.at(out, (rows, cols), data)
        return out


def _sparse_class(kind: str) -> type:
    return type(f"_Sparse_{kind}", (_SparseShim,), {"kind": kind})


class _FlameUnpickler(pickle.Unpickler):
    """Restricted unpickler: numpy, scipy.sparse (shimmed), chumpy (shimmed), safe builtins."""

    def find_class(self, module: str, name: str):
        if module == "chumpy" or module.startswith("chumpy."):
            return _ChShim
        if module.startswith("scipy.sparse"):
            kind = name.split("_")[0]
            if kind in ("csc", "csr", "coo"):
                return _sparse_class(kind)
            raise pickle.UnpicklingError(f"unsupported scipy sparse class {module}.{name}")
        if module.startswith("numpy.core"):
            module = "numpy._core" + module[len("numpy.core"):]
        if module == "numpy" or module.startswith("numpy."):
            return super().find_class(module, name)
        if module in ("copy_reg", "copyreg") and name in ("_reconstructor", "__newobj__"):
            return super().find_class("copyreg", name)
        if module == "_codecs" and name == "encode":
            return super().find_class(module, name)
        if module in ("__builtin__", "builtins") and name in _SAFE_BUILTINS:
            return super().find_class("builtins", name)
        raise pickle.UnpicklingError(f"refusing to load {module}.{name} (not numpy, scipy.sparse or chumpy)")


def _unpickle(data: bytes, path: Path):
    try:
        return _FlameUnpickler(io.BytesIO(data), encoding="latin1").load()
    except Exception as exc:  # noqa: BLE001 - pickle raises many types
        raise ValueError(f"{path}: not a readable FLAME pickle ({type(exc).__name__}: {exc})") from exc


def _read_dict(path: Path, what: str) -> dict:
    """A dict from a .pkl, a .npy holding a pickled dict (read without np.load's pickle), or a .npz."""
    if not path.is_file():
        raise ValueError(f"{path}: no such {what} file")
    raw = path.read_bytes()
    suffix = path.suffix.lower()
    if suffix == ".npz":
        try:
            with np.load(io.BytesIO(raw), allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        except Exception as exc:  # noqa: BLE001
            raise ValueError(f"{path}: not a readable .npz {what} ({exc})") from exc
    if suffix == ".npy":
        buf = io.BytesIO(raw)
        try:
            version = np.lib.format.read_magic(buf)
            read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, _, dtype = read(buf)
        except Exception as exc:  # noqa: BLE001
            raise ValueError(f"{path}: not a .npy file ({exc})") from exc
        if dtype != object:
            raise ValueError(f"{path}: expected a .npy holding a pickled dict, got a plain {dtype} array {shape}")
        obj = _unpickle(raw[buf.tell():], path)
        if isinstance(obj, np.ndarray) and obj.dtype == object and obj.size == 1:
            obj = obj.reshape(-1)[0]
    elif suffix == ".pkl":
        obj = _unpickle(raw, path)
    else:
        raise ValueError(f"{path}: unsupported {what} format '{path.suffix}' (expected .pkl, .npy or .npz)")
    if not isinstance(obj, dict):
        raise ValueError(f"{path}: expected a pickled dict, got {type(obj).__name__}")
    return {str(k): v for k, v in obj.items()}


def _as_array(value, path: Path, key: str, dtype=np.float64) -> np.ndarray:
    try:
        if isinstance(value, _ChShim):
            value = value.array()
        elif isinstance(value, _SparseShim):
            value = value.toarray()
        elif hasattr(value, "toarray"):
            value = value.toarray()
        a = np.asarray(value, dtype=dtype)
    except Exception as exc:  # noqa: BLE001
        raise ValueError(f"{path}: key '{key}': cannot read as a {np.dtype(dtype).name} array ({exc})") from exc
    if dtype == np.float64 and not np.all(np.isfinite(a)):
        raise ValueError(f"{path}: key '{key}': non-finite values")
    return a


def read_flame_pickle(path: str | Path, num_shape: int | None = None) -> dict[str, np.ndarray]:
    """The FLAME arrays of ``generic_model.pkl`` (layout in the module docstring).

    Args:
        num_shape: keep the first ``num_shape`` shape components (<= 300; None: all shape
            components, i.e. min(300, available)).
    Returns:
        dict of ``v_template`` (V, 3), ``f`` (F, 3) int64, ``shapedirs`` (V, 3, S),
        ``posedirs`` (V, 3, 9 (J - 1)), ``J_regressor`` (J, V) dense, ``weights`` (V, J),
        ``kintree_table`` (2, J) int64.
    Raises:
        ValueError naming the file and key: missing keys, wrong shapes, unreadable pickle.
    """
    path = Path(path)
    d = _read_dict(path, "FLAME model")
    missing = [k for k in _FLAME_KEYS if k not in d]
    if missing:
        raise ValueError(f"{path}: missing key(s) {missing} (a FLAME generic_model.pkl has {list(_FLAME_KEYS)})")
    out = {k: _as_array(d[k], path, k, np.int64 if k in ("f", "kintree_table") else np.float64) for k in _FLAME_KEYS}
    sd = out["shapedirs"]
    if sd.ndim != 3 or sd.shape[:2] != out["v_template"].shape:
        raise ValueError(f"{path}: key 'shapedirs': expected (V, 3, S) with V = {len(out['v_template'])}, got {sd.shape}")
    avail = min(sd.shape[2], FLAME_NUM_SHAPE)
    S = avail if num_shape is None else int(num_shape)
    if not 1 <= S <= avail:
        raise ValueError(f"{path}: key 'shapedirs': num_shape {S} outside [1, {avail}]")
    out["shapedirs"] = sd[:, :, :S]
    return out


def _rows(d: dict, path: Path, idx_key: str, bary_key: str) -> tuple[np.ndarray, np.ndarray]:
    idx = _as_array(d[idx_key], path, idx_key, np.int64)
    bary = _as_array(d[bary_key], path, bary_key)
    idx, bary = idx.reshape(-1), bary.reshape(-1, 3) if bary.size % 3 == 0 else bary
    if bary.ndim != 2 or bary.shape != (len(idx), 3):
        raise ValueError(f"{path}: key '{bary_key}': expected ({len(idx)}, 3) barycentrics for '{idx_key}', "
                         f"got {np.shape(d[bary_key])}")
    return idx, bary


def read_landmark_embedding(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 68-point iBUG embedding of a FLAME landmark file (variants in the module docstring).

    Returns:
        lmk_faces_idx (68,) int64, lmk_bary_coords (68, 3), valid (68,) bool (False only
        for jaw-line placeholders of a 51-point file without a dynamic contour).
    """
    path = Path(path)
    d = _read_dict(path, "landmark embedding")
    valid = np.ones(NUM_LANDMARKS, dtype=bool)
    if "full_lmk_faces_idx" in d and "full_lmk_bary_coords" in d:
        idx, bary = _rows(d, path, "full_lmk_faces_idx", "full_lmk_bary_coords")
    else:
        pair = next(((a, b) for a, b in (("lmk_face_idx", "lmk_b_coords"),
                                         ("static_lmk_faces_idx", "static_lmk_bary_coords"),
                                         ("lmk_faces_idx", "lmk_bary_coords")) if a in d and b in d), None)
        if pair is None:
            raise ValueError(f"{path}: missing key(s): expected 'full_lmk_faces_idx'/'full_lmk_bary_coords', "
                             f"'lmk_face_idx'/'lmk_b_coords' or 'static_lmk_faces_idx'/'static_lmk_bary_coords'; "
                             f"found {sorted(d)}")
        idx, bary = _rows(d, path, *pair)
        if len(idx) == NUM_LANDMARKS - 17:
            jaw_idx, jaw_bary = np.zeros(17, np.int64), np.full((17, 3), 1.0 / 3.0)
            if "dynamic_lmk_faces_idx" in d and "dynamic_lmk_bary_coords" in d:
                dyn_i = _as_array(d["dynamic_lmk_faces_idx"], path, "dynamic_lmk_faces_idx", np.int64)
                dyn_b = _as_array(d["dynamic_lmk_bary_coords"], path, "dynamic_lmk_bary_coords")
                if dyn_i.shape[1:] != (17,) or dyn_b.shape != dyn_i.shape + (3,) or len(dyn_i) <= YAW0_ROW:
                    raise ValueError(f"{path}: key 'dynamic_lmk_faces_idx': expected (79, 17) and (79, 17, 3), "
                                     f"got {dyn_i.shape} and {dyn_b.shape}")
                jaw_idx, jaw_bary = dyn_i[YAW0_ROW], dyn_b[YAW0_ROW]
            else:
                valid[:17] = False
            idx, bary = np.concatenate([jaw_idx, idx]), np.concatenate([jaw_bary, bary])
        elif len(idx) != NUM_LANDMARKS:
            raise ValueError(f"{path}: key '{pair[0]}': expected 68 or 51 landmarks, got {len(idx)}")
    if np.any(bary < -1e-6) or not np.allclose(bary.sum(1), 1.0, atol=1e-4):
        raise ValueError(f"{path}: landmark barycentric coordinates must be >= 0 and sum to 1")
    return idx, bary, valid


def read_scalp(path: str | Path, faces: np.ndarray, num_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Scalp faces (Fs,) into ``faces`` and per-vertex UV (V, 2), NaN off the scalp (layouts above)."""
    path = Path(path)
    d = _read_dict(path, "scalp region")
    if "scalp_uv" not in d:
        raise ValueError(f"{path}: missing key 'scalp_uv'")
    try:
        uv_in = np.asarray(d["scalp_uv"], dtype=np.float64)  # NaN allowed off the scalp
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: key 'scalp_uv': not a float array ({exc})") from exc
    if "scalp_faces" in d:
        sf = _as_array(d["scalp_faces"], path, "scalp_faces", np.int64).reshape(-1)
        if sf.size == 0 or sf.min() < 0 or sf.max() >= len(faces):
            raise ValueError(f"{path}: key 'scalp_faces': empty or out of range [0, {len(faces)})")
        used = np.unique(faces[sf])
    elif "scalp_vertex_idx" in d:
        vi = _as_array(d["scalp_vertex_idx"], path, "scalp_vertex_idx", np.int64).reshape(-1)
        if vi.size == 0 or vi.min() < 0 or vi.max() >= num_vertices:
            raise ValueError(f"{path}: key 'scalp_vertex_idx': empty or out of range [0, {num_vertices})")
        if uv_in.shape != (len(vi), 2):
            raise ValueError(f"{path}: key 'scalp_uv': expected ({len(vi)}, 2) for 'scalp_vertex_idx', got {uv_in.shape}")
        inside = np.zeros(num_vertices, bool)
        inside[vi] = True
        sf = np.flatnonzero(inside[faces].all(1))
        if sf.size == 0:
            raise ValueError(f"{path}: key 'scalp_vertex_idx': no face has all three vertices in the scalp")
        full = np.full((num_vertices, 2), np.nan)
        full[vi] = uv_in
        uv_in, used = full, np.unique(faces[sf])
    else:
        raise ValueError(f"{path}: missing key: expected 'scalp_faces' or 'scalp_vertex_idx' (found {sorted(d)})")
    if uv_in.shape == (len(used), 2) and uv_in.shape != (num_vertices, 2):
        full = np.full((num_vertices, 2), np.nan)
        full[used] = uv_in
        uv_in = full
    if uv_in.shape != (num_vertices, 2):
        raise ValueError(f"{path}: key 'scalp_uv': expected ({num_vertices}, 2) or ({len(used)}, 2), got {uv_in.shape}")
    s = uv_in[used]
    if not np.all(np.isfinite(s)) or s.min() < 0 or s.max() > 1:
        raise ValueError(f"{path}: key 'scalp_uv': scalp vertices need finite UV in [0, 1]")
    return np.sort(sf), uv_in


def load_flame(model_path: str | Path, landmarks_path: str | Path, scalp_path: str | Path, *,
               num_shape: int | None = None, name: str = "FLAME") -> HeadModel:
    """A HeadModel from FLAME's ``generic_model.pkl``, a landmark embedding and a scalp file.

    Args:
        model_path: FLAME ``generic_model.pkl``.
        landmarks_path: landmark embedding (``landmark_embedding.npy``, ``flame_static_embedding.pkl``, .npz).
        scalp_path: scalp region ``.npz`` (layout in the module docstring).
        num_shape: shape components kept (None: all 300).
    Returns:
        HeadModel (FLAME frame, metres); ``meta`` has ``head_center``/``head_radius`` (the
        bounding sphere of the mesh grown by 5 cm for hair), ``lmk_valid`` (68,) bool and
        the source paths.
    Raises:
        ValueError naming the file and key of any problem.
    """
    model_path, landmarks_path, scalp_path = Path(model_path), Path(landmarks_path), Path(scalp_path)
    arrays = read_flame_pickle(model_path, num_shape)
    v, f = arrays["v_template"], arrays["f"]
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or f.min() < 0 or f.max() >= len(v):
        raise ValueError(f"{model_path}: key 'f'/'v_template': expected (V, 3) vertices and (F, 3) faces in range, "
                         f"got {v.shape} and {f.shape}")
    lmk_idx, lmk_bary, valid = read_landmark_embedding(landmarks_path)
    if lmk_idx.min() < 0 or lmk_idx.max() >= len(f):
        raise ValueError(f"{landmarks_path}: landmark face index out of range [0, {len(f)}) of {model_path}")
    scalp_faces, scalp_uv = read_scalp(scalp_path, f, len(v))
    center = 0.5 * (v.min(0) + v.max(0))
    meta = {"head_center": center, "head_radius": float(np.linalg.norm(v - center, axis=1).max()) + 0.05,
            "lmk_valid": valid, "source": {"model": str(model_path), "landmarks": str(landmarks_path),
                                           "scalp": str(scalp_path)}, "units": "metres",
            "frame": "FLAME: +y up, +z face direction, +x subject's left"}
    try:
        return HeadModel(**arrays, lmk_faces_idx=lmk_idx, lmk_bary_coords=lmk_bary, scalp_faces=scalp_faces,
                         scalp_uv=scalp_uv, name=name, meta=meta)
    except ValueError as exc:
        raise ValueError(f"{model_path}: {exc}") from exc
