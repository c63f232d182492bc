"""A whole synthetic subject: shaped template bust + procedural hairstyle, rendered from a rig.

``generate_subject`` writes either a hairlib scene folder (``hairlib.io.scene`` layout) or an
H3DS-layout folder, plus the ground truth every evaluation needs::

    <out>/gt/strands.hair      ground-truth strands, metres (world frame)
    <out>/gt/bust.obj          the shaped bust mesh, metres
    <out>/gt/head.npz          betas (S,), vertices (V, 3), faces (F, 3), landmarks3d (68, 3) metres,
                               head_model (name), head_center (3,), head_radius
    <out>/gt/depth/NNN.npz     key "depth": (H, W) float32 OpenCV z-depth, metres, inf = background

The scene's scale_mat maps the unit sphere to the head model's head sphere
(``meta["head_center"]``, ``meta["head_radius"]``), and the cameras look at its centre from
:func:`hairlib.geometry.rigs.distance_for_sphere` (the sphere fills 90% of the shorter side).
Everything is deterministic for ``config.seed`` (betas, hairstyle, rig jitter, sampler seeds).
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import numpy as np

import hairlib
from hairlib.head.model import HeadModel
from hairlib.io.scene_types import Camera
from hairlib.io.strandset import StrandSet
from hairlib.geometry.rigs import distance_for_sphere
from hairlib.synth.cameras import LAYOUTS, camera_rig
from hairlib.synth.render import HAIR_COLORS, MELANIN_JITTER, RenderedView, default_strand_radius, render_views

log = logging.getLogger("hairlib.synth")

FRAME_FILL = 0.9  # fraction of the shorter image side spanned by the head sphere
FACE_MARGIN = 0.012  # metres around the landmarks' box that still counts as the face region


@dataclass(frozen=True)
class SyntheticSubjectConfig:
    """Everything that defines a synthetic subject (JSON-serialisable; stored in scene.json).

    The typed config of rule ``synthetic_subject`` (profiles: ``hairlib.synth.config.PROFILES``;
    defaults are the ``preview`` sizes; the workflow's config key ``rig`` is the field ``layout``).

    Attributes:
        style, length, parting: hairstyle (``hairlib.synth.hairstyle.HairstyleParams``):
            style "straight" | "wavy" | "curly", length class "short" | "medium" | "long",
            parting "none" | "center" | "left" | "right".
        num_strands: ground-truth strand count (10k stand in for ~100k real strands).
        num_views, width, height, layout, fov_deg: camera rig (``camera_rig``).
        seed: seeds betas, hairstyle, rig jitter and the renderer's samplers.
        spp: samples per pixel of the RGB pass.
        shape_std: betas ~ N(0, shape_std^2) for every shape component (0: the template).
        hair_color: a name of ``HAIR_COLORS`` or (eumelanin, pheomelanin).
        strand_radius: render radius in metres, None: ``default_strand_radius``.
        melanin_jitter: per-strand colour variation, std of the log melanin multiplier
            (``hairlib.synth.render``; 0: one uniform colour, as before this field existed).
    """

    style: Literal["straight", "wavy", "curly"] = "straight"
    length: Literal["short", "medium", "long"] = "medium"
    parting: Literal["none", "center", "left", "right"] = "left"
    num_strands: int = 10000
    num_views: int = 16
    width: int = 256
    height: int = 256
    seed: int = 0
    layout: Literal["mixed", "ring", "elevated", "top"] = "mixed"  # synth.cameras.LAYOUTS
    spp: int = 16
    shape_std: float = 1.0
    hair_color: str | tuple = "brown"
    strand_radius: float | None = None
    fov_deg: float = 30.0
    melanin_jitter: float = MELANIN_JITTER

    def hairstyle_params(self):
        """The ``HairstyleParams`` of this subject (clumping / noise at their defaults)."""
        from hairlib.synth.hairstyle import HairstyleParams

        return HairstyleParams(style=self.style, length=self.length, num_strands=int(self.num_strands),
                               parting=self.parting, seed=int(self.seed))

    def validate(self) -> None:
        """Raise ValueError naming the field when a value is out of range."""
        def bad(key: str, msg: str) -> ValueError:
            return ValueError(f"synth/subject.py SyntheticSubjectConfig: key '{key}': {msg}")

        try:
            self.hairstyle_params().validate()
        except (ValueError, TypeError) as e:
            raise ValueError(f"synth/subject.py SyntheticSubjectConfig: {e}") from e
        for key, lo in (("num_strands", 1), ("num_views", 1), ("spp", 1)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise bad(key, f"must be an integer >= {lo}, got {v!r}")
        if self.layout not in LAYOUTS:
            raise bad("layout", f"must be one of {LAYOUTS}, got {self.layout!r}")
        if not (isinstance(self.shape_std, (int, float)) and 0 <= self.shape_std < 10):
            raise bad("shape_std", f"must be in [0, 10), got {self.shape_std!r}")
        if isinstance(self.hair_color, str) and self.hair_color not in HAIR_COLORS:
            raise bad("hair_color", f"unknown colour {self.hair_color!r}; use one of {sorted(HAIR_COLORS)}")
        if self.strand_radius is not None and not (math.isfinite(self.strand_radius) and self.strand_radius > 0):
            raise bad("strand_radius", f"must be None or > 0 metres, got {self.strand_radius!r}")
        mj = self.melanin_jitter
        if isinstance(mj, bool) or not isinstance(mj, (int, float)) or not (math.isfinite(mj) and 0 <= mj <= 2):
            raise bad("melanin_jitter", f"must be a number in [0, 2], got {mj!r}")


def face_region(vertices: np.ndarray, faces: np.ndarray, landmarks3d: np.ndarray) -> np.ndarray:
    """Vertex indices of the face: inside the landmarks' box grown by FACE_MARGIN, facing +z.

    Args:
        vertices: (V, 3) bust, metres, FLAME frame (+z forward); faces: (F, 3).
        landmarks3d: (68, 3) metres.
    Returns:
        (k,) int64 sorted vertex indices.
    """
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=False)
    lo = landmarks3d.min(0) - FACE_MARGIN
    hi = landmarks3d.max(0) + FACE_MARGIN
    inside = np.all((vertices[:, :2] >= lo[:2]) & (vertices[:, :2] <= hi[:2]), axis=1) & (vertices[:, 2] >= lo[2])
    facing = mesh.vertex_normals[:, 2] > 0.2
    return np.flatnonzero(inside & facing).astype(np.int64)


@dataclass
class SubjectGeometry:
    """The ground truth of a subject before rendering (world frame, metres).

    Attributes:
        head: the HeadModel; betas: (S,) shape coefficients; vertices: (V, 3) shaped bust;
        landmarks3d: (68, 3); strands: the hairstyle; cameras: the rig; center (3,) and
        radius: the head sphere the cameras frame and the scale_mat normalises.
    """

    head: HeadModel
    betas: np.ndarray
    vertices: np.ndarray
    landmarks3d: np.ndarray
    strands: StrandSet
    cameras: list[Camera]
    center: np.ndarray
    radius: float


def build_subject(config: SyntheticSubjectConfig) -> SubjectGeometry:
    """Shaped head, hairstyle and camera rig of ``config`` (deterministic for its seed)."""
    from hairlib.head.template import template_head
    from hairlib.synth.hairstyle import generate_hairstyle

    if not isinstance(config, SyntheticSubjectConfig):
        raise ValueError(f"synth/subject.py: config must be a SyntheticSubjectConfig, got {type(config).__name__}")
    config.validate()
    rng = np.random.default_rng(config.seed)
    head = template_head()
    n_shape = head.shapedirs.shape[2]
    betas = rng.normal(0.0, config.shape_std, n_shape) if config.shape_std > 0 else np.zeros(n_shape)
    verts = head.shaped_vertices(betas)
    lmk = head.landmarks(verts)
    strands = generate_hairstyle(head, config.hairstyle_params(), vertices=verts)
    center = np.asarray(head.meta["head_center"], dtype=np.float64).reshape(3)
    radius = float(head.meta["head_radius"])
    dist = distance_for_sphere(radius, config.width, config.height, config.fov_deg, fill=FRAME_FILL)
    cams = camera_rig(config.num_views, config.width, config.height, target=center, distance=dist,
                      fov_deg=config.fov_deg, layout=config.layout, seed=config.seed)
    return SubjectGeometry(head, betas, verts, lmk, strands, cams, center, radius)


def render_subject(config: SyntheticSubjectConfig, geom: SubjectGeometry) -> list[RenderedView]:
    """Render every view of ``geom`` with the config's spp, strand radius, colour and seed."""
    return render_views(geom.vertices, geom.head.f, geom.strands, geom.cameras, spp=config.spp,
                        strand_radius=config.strand_radius, hair_color=config.hair_color, seed=config.seed,
                        melanin_jitter=float(config.melanin_jitter))


def _write_gt(root: Path, g: SubjectGeometry, views: list[RenderedView]) -> None:
    from hairlib.io.meshes import write_mesh
    from hairlib.io.strands import write_strands

    gt = root / "gt"
    (gt / "depth").mkdir(parents=True, exist_ok=True)
    write_strands(gt / "strands.hair", g.strands)
    write_mesh(gt / "bust.obj", g.vertices, g.head.f)
    np.savez_compressed(gt / "head.npz", betas=np.asarray(g.betas, np.float64), vertices=np.asarray(g.vertices, np.float64),
                        faces=np.asarray(g.head.f, np.int64), landmarks3d=np.asarray(g.landmarks3d, np.float64),
                        head_model=np.array(str(g.head.name)), head_center=g.center, head_radius=np.float64(g.radius))
    for i, v in enumerate(views):
        np.savez_compressed(gt / "depth" / f"{i:03d}.npz", depth=v.depth.astype(np.float32))


def write_subject(
    out_dir: str | Path,
    config: SyntheticSubjectConfig,
    geom: SubjectGeometry,
    views: list[RenderedView],
    *,
    layout: Literal["scene", "h3ds"] = "scene",
    overwrite: bool = False,
) -> Path:
    """Write a rendered subject (layouts as in :func:`generate_subject`); returns ``out_dir``."""
    from hairlib.io.cameras import normalisation_from_sphere

    if layout not in ("scene", "h3ds"):
        raise ValueError(f"synth/subject.py: layout must be 'scene' or 'h3ds', got {layout!r}")
    if len(views) != len(geom.cameras):
        raise ValueError(f"synth/subject.py: {len(views)} rendered views for {len(geom.cameras)} cameras")
    root = Path(out_dir)
    scale_mat = normalisation_from_sphere(geom.center, geom.radius)
    radius_used = config.strand_radius if config.strand_radius is not None else default_strand_radius(geom.strands, geom.cameras)
    meta = {
        "source": "hairlib.synth",
        "hairlib_version": hairlib.__version__,
        "units": "m",
        "config": asdict(config),
        "head_model": str(geom.head.name),
        "head_sphere": {"center": geom.center.tolist(), "radius": geom.radius},
        "strand_render_radius_m": float(radius_used),
        "num_strands": int(geom.strands.num_strands),
        "depth": "gt/depth/NNN.npz key 'depth': OpenCV z-depth, metres, inf = background",
    }
    root.mkdir(parents=True, exist_ok=True)
    if layout == "scene":
        from hairlib.io.scene import write_scene

        write_scene(root, images=[v.rgb for v in views], cameras=geom.cameras, hair_masks=[v.hair_mask for v in views],
                    bust_masks=[v.bust_mask for v in views], scale_mat=scale_mat, meta=meta, overwrite=overwrite)
    else:
        from hairlib.io.h3ds import write_h3ds

        verts, lmk = geom.vertices, geom.landmarks3d
        nearest = np.argmin(((lmk[:, None, :] - verts[None, :, :]) ** 2).sum(-1), axis=1)
        landmarks = {f"lmk{k:02d}": int(j) for k, j in enumerate(nearest)}
        regions = {"face": face_region(verts, geom.head.f, lmk)}
        masks = [np.clip(v.hair_mask + v.bust_mask, 0.0, 1.0) for v in views]
        write_h3ds(root, [v.rgb for v in views], geom.cameras, verts, geom.head.f, landmarks, regions, masks,
                   scale_mat=scale_mat)
        (root / "scene.json").write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
    _write_gt(root, geom, views)
    return root


def generate_subject(
    out_dir: str | Path,
    config: SyntheticSubjectConfig,
    *,
    layout: Literal["scene", "h3ds"] = "scene",
    overwrite: bool = False,
) -> Path:
    """Build, render and write one synthetic subject.

    Args:
        out_dir: output folder (created).
        config: the subject.
        layout: "scene" - hairlib scene folder (images, hair/bust masks, cameras.npz,
            scene.json); "h3ds" - H3DS layout (full_head.obj = the bust in mm, landmarks.txt
            = nearest bust vertex of each of the 68 landmarks, regions/face.txt, full-head
            masks = hair + bust coverage, plus scene.json). Both get the ``gt/`` folder
            (module docstring).
        overwrite: replace an existing scene in ``out_dir``.
    Returns:
        ``out_dir`` as a Path.
    """
    if layout not in ("scene", "h3ds"):
        raise ValueError(f"synth/subject.py generate_subject: layout must be 'scene' or 'h3ds', got {layout!r}")
    root = Path(out_dir)
    t0 = time.perf_counter()
    geom = build_subject(config)
    t1 = time.perf_counter()
    log.info("subject %s: %s hair, %d strands, %d views %dx%d, built in %.1f s", root.name, config.style,
             geom.strands.num_strands, len(geom.cameras), config.width, config.height, t1 - t0)
    views = render_subject(config, geom)
    t2 = time.perf_counter()
    log.info("subject %s: rendered in %.1f s", root.name, t2 - t1)
    write_subject(root, config, geom, views, layout=layout, overwrite=overwrite)
    log.info("subject %s: written to %s in %.1f s (%.1f s total)", root.name, root, time.perf_counter() - t2,
             time.perf_counter() - t0)
    return root
