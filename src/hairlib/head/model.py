"""A head/bust model in FLAME's layout (template, blendshapes, joints, skinning, landmarks).

Frame (FLAME's): metres, +y up, +z the direction the face looks (forward), +x the
subject's left. The model can be our procedural template bust
(:func:`hairlib.head.template.build_template_head`) or, later, a real FLAME model: the
attribute names and shapes follow FLAME's ``generic_model.pkl`` (``v_template``, ``f``,
``shapedirs``, ``posedirs``, ``J_regressor``, ``weights``, ``kintree_table``) and its
landmark embedding (``lmk_faces_idx``, ``lmk_bary_coords``), plus hairlib's scalp region.

On disk (:meth:`HeadModel.save` / :func:`hairlib.head.loading.load_head_model`) a model is an ``.npz`` with
exactly those key names, plus ``scalp_faces``, ``scalp_uv``, ``name`` and ``meta_json``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: FLAME's joints: 0 global/root, 1 neck, 2 jaw, 3 left eye, 4 right eye.
JOINT_NAMES: tuple[str, ...] = ("global", "neck", "jaw", "left_eye", "right_eye")
#: FLAME's kinematic tree; row 0 parents (root's parent -1), row 1 joint ids.
FLAME_KINTREE = np.array([[-1, 0, 1, 1, 1], [0, 1, 2, 3, 4]], dtype=np.int64)
_UINT32_MINUS_ONE = 4294967295
NUM_LANDMARKS = 68

_ARRAY_KEYS = (
    "v_template", "f", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table",
    "lmk_faces_idx", "lmk_bary_coords", "scalp_faces", "scalp_uv",
)


def _json_ready(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, dict):
        return {str(k): _json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_ready(v) for v in obj]
    return obj


@dataclass
class HeadModel:
    """A bust/head model in FLAME's layout; V vertices, F faces, S shape components, J joints.

    Attributes:
        v_template: (V, 3) float64 rest vertices, metres, FLAME frame.
        f: (F, 3) int64 triangles, counter-clockwise seen from outside; the whole bust is
            one closed (watertight) surface.
        shapedirs: (V, 3, S) shape blendshapes, metres per unit beta.
        posedirs: (V, 3, 9 * (J - 1)) pose-corrective blendshapes (FLAME's layout: per
            non-root joint the 9 entries of ``R - I``). Our template has none: all zeros.
        J_regressor: (J, V) joint regressor, rows sum to 1 (J = J_regressor @ vertices).
        weights: (V, J) linear-blend-skinning weights, rows sum to 1.
        kintree_table: (2, J) int64; row 0 parents (root's parent -1; FLAME's uint32 files
            store 4294967295, which is accepted and turned into -1), row 1 joint ids.
        lmk_faces_idx: (68,) int64 face index of each iBUG-68 landmark.
        lmk_bary_coords: (68, 3) barycentric coordinates of each landmark in its face.
        scalp_faces: (Fs,) int64 indices into ``f`` of the scalp (hair-growing) region.
        scalp_uv: (V, 2) float64 scalp UV in [0, 1]^2 for vertices of scalp faces, NaN elsewhere.
        name: model name.
        meta: free-form; at least ``head_center`` (3,) metres and ``head_radius`` (metres),
            a sphere enclosing the head and its hair region (cameras, NeuS normalisation).
    """

    v_template: np.ndarray
    f: np.ndarray
    shapedirs: np.ndarray
    posedirs: np.ndarray
    J_regressor: np.ndarray
    weights: np.ndarray
    kintree_table: np.ndarray
    lmk_faces_idx: np.ndarray
    lmk_bary_coords: np.ndarray
    scalp_faces: np.ndarray
    scalp_uv: np.ndarray
    name: str = "hairlib-template-bust"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.v_template = np.asarray(self.v_template, dtype=np.float64)
        self.f = np.asarray(self.f, dtype=np.int64)
        self.shapedirs = np.asarray(self.shapedirs, dtype=np.float64)
        self.posedirs = np.asarray(self.posedirs, dtype=np.float64)
        self.J_regressor = np.asarray(
            self.J_regressor.toarray() if hasattr(self.J_regressor, "toarray") else self.J_regressor,
            dtype=np.float64,
        )
        self.weights = np.asarray(self.weights, dtype=np.float64)
        kt = np.asarray(self.kintree_table).astype(np.int64)
        kt[kt == _UINT32_MINUS_ONE] = -1
        self.kintree_table = kt
        self.lmk_faces_idx = np.asarray(self.lmk_faces_idx, dtype=np.int64).reshape(-1)
        self.lmk_bary_coords = np.asarray(self.lmk_bary_coords, dtype=np.float64)
        self.scalp_faces = np.asarray(self.scalp_faces, dtype=np.int64).reshape(-1)
        self.scalp_uv = np.asarray(self.scalp_uv, dtype=np.float64)
        self.meta = dict(self.meta)
        self.validate()

    # ------------------------------------------------------------------ checks
    def validate(self, source: str = "HeadModel") -> None:
        """Check shapes and index ranges; raise ValueError naming ``source`` and the key."""

        def bad(key: str, msg: str) -> ValueError:
            return ValueError(f"{source}: key '{key}': {msg}")

        v = self.v_template
        if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4:
            raise bad("v_template", f"expected (V, 3) with V >= 4, got {v.shape}")
        nv = len(v)
        if self.f.ndim != 2 or self.f.shape[1] != 3 or len(self.f) == 0:
            raise bad("f", f"expected (F, 3), got {self.f.shape}")
        if self.f.min() < 0 or self.f.max() >= nv:
            raise bad("f", f"vertex index out of range [0, {nv})")
        if self.shapedirs.ndim != 3 or self.shapedirs.shape[:2] != (nv, 3):
            raise bad("shapedirs", f"expected ({nv}, 3, S), got {self.shapedirs.shape}")
        nj = self.J_regressor.shape[0] if self.J_regressor.ndim == 2 else -1
        if self.J_regressor.ndim != 2 or self.J_regressor.shape[1] != nv:
            raise bad("J_regressor", f"expected (J, {nv}), got {self.J_regressor.shape}")
        if self.posedirs.shape != (nv, 3, 9 * (nj - 1)):
            raise bad("posedirs", f"expected ({nv}, 3, {9 * (nj - 1)}), got {self.posedirs.shape}")
        if self.weights.shape != (nv, nj):
            raise bad("weights", f"expected ({nv}, {nj}), got {self.weights.shape}")
        if self.kintree_table.shape != (2, nj):
            raise bad("kintree_table", f"expected (2, {nj}), got {self.kintree_table.shape}")
        if self.lmk_faces_idx.shape != (NUM_LANDMARKS,) or self.lmk_bary_coords.shape != (NUM_LANDMARKS, 3):
            raise bad("lmk_faces_idx", f"expected (68,) and (68, 3) barycentrics, got "
                      f"{self.lmk_faces_idx.shape} and {self.lmk_bary_coords.shape}")
        for key, idx in (("lmk_faces_idx", self.lmk_faces_idx), ("scalp_faces", self.scalp_faces)):
            if idx.size and (idx.min() < 0 or idx.max() >= len(self.f)):
                raise bad(key, f"face index out of range [0, {len(self.f)})")
        if self.scalp_uv.shape != (nv, 2):
            raise bad("scalp_uv", f"expected ({nv}, 2), got {self.scalp_uv.shape}")

    # --------------------------------------------------------------- geometry
    @property
    def num_shape(self) -> int:
        return int(self.shapedirs.shape[2])

    def shaped_vertices(self, betas: np.ndarray | None = None) -> np.ndarray:
        """(V, 3) metres: ``v_template + shapedirs[..., :len(betas)] @ betas`` (rest pose)."""
        if betas is None:
            return self.v_template.copy()
        betas = np.asarray(betas, dtype=np.float64).reshape(-1)
        if len(betas) > self.num_shape:
            raise ValueError(f"HeadModel.shaped_vertices: {len(betas)} betas for {self.num_shape} shape components")
        return self.v_template + self.shapedirs[:, :, : len(betas)] @ betas

    def joints(self, vertices: np.ndarray) -> np.ndarray:
        """(J, 3) joint locations regressed from (V, 3) vertices."""
        return self.J_regressor @ np.asarray(vertices, dtype=np.float64)

    def landmarks(self, vertices: np.ndarray) -> np.ndarray:
        """(68, 3) iBUG-68 landmarks (barycentric embedding) on (V, 3) vertices, metres."""
        vertices = np.asarray(vertices, dtype=np.float64)
        if vertices.shape != self.v_template.shape:
            raise ValueError(f"HeadModel.landmarks: vertices {vertices.shape}, expected {self.v_template.shape}")
        tri = vertices[self.f[self.lmk_faces_idx]]  # (68, 3, 3)
        return np.einsum("lk,lkc->lc", self.lmk_bary_coords, tri)

    def scalp_mesh(self, vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The scalp sub-mesh of (V, 3) vertices.

        Returns:
            verts (Vs, 3) metres, faces (Fs, 3) int64 re-indexed into verts (same
            orientation as ``f``), uv (Vs, 2) in [0, 1]^2.
        """
        vertices = np.asarray(vertices, dtype=np.float64)
        if vertices.shape != self.v_template.shape:
            raise ValueError(f"HeadModel.scalp_mesh: vertices {vertices.shape}, expected {self.v_template.shape}")
        faces = self.f[self.scalp_faces]
        used, inv = np.unique(faces.reshape(-1), return_inverse=True)
        return vertices[used], inv.reshape(-1, 3).astype(np.int64), self.scalp_uv[used]

    # -------------------------------------------------------------------- I/O
    def save(self, path: str | Path) -> None:
        """Write an ``.npz`` with FLAME's key names (see module docstring)."""
        path = Path(path)
        if path.suffix != ".npz":
            raise ValueError(f"{path}: HeadModel.save writes .npz only")
        arrays = {k: getattr(self, k) for k in _ARRAY_KEYS}
        np.savez_compressed(path, **arrays, name=np.array(self.name), meta_json=np.array(json.dumps(_json_ready(self.meta))))
