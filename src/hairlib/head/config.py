"""The head stage's typed config (:class:`HeadConfig`, config key ``head``) and its three profiles.

The head model (the FLAME-layout template or a FLAME file) is fitted to every subject, either to
the 68 landmarks of every view (``backend: landmarks``, :func:`hairlib.head.fit.fit_head`) or to
a given head mesh / point cloud (``backend: mesh``, :func:`hairlib.head.fit_mesh.fit_head_to_mesh`).
Lengths are in pixels where marked ``px``; the mesh fit's are in model metres. This module
imports no torch (the workflow resolves the config when it is parsed).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

HeadBackend = Literal["landmarks", "mesh"]


@dataclass(frozen=True)
class MeshFitSettings:
    """Sizes and weights of the mesh fit."""

    target_samples: int = 8000
    """points drawn on the target (area-uniform on a mesh, a random subset of a cloud)."""
    model_samples: int = 5000
    """model vertices used (a fixed random subset)."""
    search_samples: int = 600
    """points of each set in the search over starting rotations."""
    search_iters: int = 12
    """trimmed similarity-ICP iterations per starting rotation in the search."""
    refine_starts: int = 3
    """best starts refined on all samples."""
    icp_iters: int = 25
    """trimmed similarity-ICP iterations of each refined start."""
    rounds: int = 6
    """stage-2 rounds (nearest neighbours recomputed before each; the first fits the similarity only)."""
    lbfgs_iters: int = 50
    """L-BFGS iterations per round."""
    huber: float = 0.005
    """delta of the pseudo-Huber residuals, model metres (the loss is in units of delta^2)."""
    point_weight: float = 0.05
    """weight of the point-to-point Chamfer beside the point-to-plane one."""
    normal_weight: float = 0.02
    """w_n: weight of the unoriented normal term."""
    shape_reg: float = 1e-6
    """lambda on ||beta||^2."""
    trim: float = 2.5
    """ICP drops pairs farther than ``trim`` x their median distance."""
    seed: int = 0
    """seed of the target and model subsets."""


@dataclass(frozen=True)
class HeadConfig:
    """Settings of rule ``head``. Every profile holds the same values: the ones the rule ran with
    under every profile before this config existed (the defaults of ``fit_head`` and
    ``MeshFitSettings``); no profile has been measured to need others."""

    backend: HeadBackend = "landmarks"
    """'landmarks' (fit to the 68 landmarks of every view, rule landmarks) or 'mesh' (fit to the
    triangle mesh or point cloud at ``mesh``, by Chamfer and normal terms; for subjects without a
    visible face)."""
    mesh: str | None = None
    """Head mesh or point cloud of the 'mesh' backend (.obj/.ply/.stl/.off, .xyz, .npy (N, 3) or
    .npz key points), scene frame and units; '{subject}' in the path is replaced by the subject id.
    Required with backend 'mesh'."""
    model: str = "template"
    """'template' (hairlib's procedural bust in FLAME layout) or the path of a FLAME
    generic_model.pkl or of a head model .npz in hairlib's FLAME layout."""
    landmark_embedding: str | None = None
    """FLAME landmark embedding (.npy/.npz); None: landmark_embedding.npy beside the model."""
    scalp: str | None = None
    """Scalp region and UV (.npz with scalp_faces or scalp_vertex_idx, and scalp_uv); None:
    scalp.npz beside the model."""
    silhouette: bool = False
    """Add the bust / person-mask silhouette term L_sil to stage 2 of the landmark fit (slower;
    fits neck and shoulders too)."""

    # ------------------------------------------------------------------ landmark fit (backend 'landmarks')
    num_shape: int | None = None
    """Shape components beta fitted (None: all of the model's)."""
    noise_px: float = 2.0
    """Assumed landmark noise, px (sets the default ``shape_reg``)."""
    shape_reg: float | None = None
    """lambda of L_shape = lambda ||beta||^2 (None: noise_px^2 / (2 N), N the observations)."""
    huber_px: float = 5.0
    """delta of the pseudo-Huber loss rho, px."""
    silhouette_weight: float = 1.0
    """w_sil, weight of the silhouette term (with ``silhouette``)."""
    stage_iters: tuple[int, int] = (60, 100)
    """L-BFGS iterations of stage 1 (similarity) and stage 2 (similarity and shape)."""
    num_sample_vertices: int = 1500
    """Model vertices sampled for the silhouette term."""
    seed: int = 0
    """Seed of the landmark fit's silhouette samples (the workflow adds the global seed)."""

    # ------------------------------------------------------------------ mesh fit (backend 'mesh')
    mesh_fit: MeshFitSettings = field(default_factory=MeshFitSettings)
    """Sizes, weights and seed of the mesh fit (config key ``head.mesh_fit``: a mapping of these fields)."""

    def validate(self) -> None:
        """Raise ValueError naming the config key of a value out of range."""
        if self.num_shape is not None and self.num_shape < 1:
            raise ValueError(f"config key 'head.num_shape': must be >= 1 or null, got {self.num_shape}")
        for key in ("noise_px", "huber_px"):
            if not getattr(self, key) > 0:
                raise ValueError(f"config key 'head.{key}': must be > 0, got {getattr(self, key)!r}")
        if self.shape_reg is not None and self.shape_reg < 0:
            raise ValueError(f"config key 'head.shape_reg': must be >= 0 or null, got {self.shape_reg!r}")
        if self.silhouette_weight < 0:
            raise ValueError(f"config key 'head.silhouette_weight': must be >= 0, got {self.silhouette_weight!r}")
        if any(int(n) < 1 for n in self.stage_iters):
            raise ValueError(f"config key 'head.stage_iters': two iteration counts >= 1, got {list(self.stage_iters)}")
        if self.num_sample_vertices < 1:
            raise ValueError(f"config key 'head.num_sample_vertices': must be >= 1, got {self.num_sample_vertices}")

    def fit_kwargs(self) -> dict:
        """Keyword arguments of :func:`hairlib.head.fit.fit_head` (landmark fit)."""
        return {"num_shape": self.num_shape, "noise_px": self.noise_px, "shape_reg": self.shape_reg,
                "huber_px": self.huber_px, "silhouette_weight": self.silhouette_weight,
                "stage_iters": tuple(int(n) for n in self.stage_iters),
                "num_sample_vertices": self.num_sample_vertices, "seed": self.seed}


PROFILES: dict[str, HeadConfig] = {
    "test": HeadConfig(),
    "preview": HeadConfig(),
    "paper": HeadConfig(),  # supplement, "FLAME fitting": L-BFGS in two stages, as above
}
