"""Typed config of the visible-surface rule (:class:`SurfaceConfig`) and its three profiles.

Lengths are in the scene's world frame (metres for metric scenes) unless marked "unit frame":
NeuS's normalised frame where the scene's bounding sphere (``scale_mat``) is the unit sphere, the
frame the official code's constants are quoted in (its scalp cut at 0.07, its top cameras at
distance 2).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal


@dataclass(frozen=True)
class SurfaceConfig:
    """Visible hair surface S (supplement, "Visible surface extraction"). Defaults: ``preview``."""

    level: float = 0.0
    """iso-level of both SDFs for marching cubes, metres (0: the zero level set)."""
    min_views: int = 0
    """a hair vertex is kept when it is seen in MORE than this many views: 0 is the paper's text ("visible
    from at least one view"), the official code uses 2 (profile ``paper``). With 16 training + 3 top
    views, > 2 drops visible surface seen from few directions (crevices, the nape, the sides): surface
    recall of the GT oracle 0.86 against 0.92 (2 mm tubes, benchmarks/reports/surface_visibility.md)."""
    keep_faces: Literal["all", "any"] = "any"
    """which hair faces make S: 'any': those with at least one kept vertex (a face is visible when
    some part of it is, the paper's "hair faces that are visible from at least one view"); 'all':
    those whose three vertices are kept (one hidden vertex in a crevice of the marching-cubes
    surface then opens a hole of its whole one-ring)."""
    top_cameras: int = 3
    """extra cameras looking down on the head (the official code adds three for H3DS); 0: none."""
    top_elevations_deg: tuple[float, ...] = (80.0, 90.0, 100.0)
    """elevation of each top camera above the head's horizontal plane, degrees (90: straight down;
    above 90 the camera has passed over to the back of the head), used in this order."""
    top_distance: float = 2.0
    """distance of the top cameras from the bounding-sphere centre, unit frame (the official code: 2)."""
    top_image_size: int = 512
    """image size of the top cameras, pixels (only the frustum test depends on it)."""
    occlusion_eps: float = 1.0
    """a vertex counts as seen when nothing hits its camera ray more than this many voxels of the
    hair grid before it. Beyond the ray caster's float32 round-off on the vertex's own faces (the
    official-code profile ``paper``: 0.5), one voxel is the resolution of the marching-cubes surface:
    a hit within it lies on the vertex's own neighbourhood, e.g. the next bump of a rough
    union-of-strands surface, and not on a layer in front (measured: +0.5 % recall, -0.03 % of S's
    samples off the first layer; 2 voxels: +1.3 %, -0.3 %)."""
    remesh: Literal["cluster", "none"] = "none"
    """'cluster': isotropic vertex clustering of the kept faces to ``target_vertices`` (module
    hairlib.surface.remesh; the official pipeline remeshes by hand, profile ``paper``); 'none': keep
    the marching-cubes faces as they are. Stage II reads only S's samples (``points.npz``), which are
    area-uniform either way; clustering collapses features thinner than its cell (single strands,
    lock tips) and merges close sheets: -4 % surface recall on the GT oracle at 10k vertices, -2 %
    at 40k (benchmarks/reports/surface_visibility.md)."""
    target_vertices: int = 10_000
    """vertices of the remeshed S (the official pipeline's manual MeshLab remesh: about 10k)."""
    target_tolerance: float = 0.05
    """relative tolerance on ``target_vertices`` of the cell-size search."""
    min_component_faces: int = 10
    """connected pieces of S with fewer faces than this are dropped after remeshing (speckles of
    single visible vertices); 0 keeps everything."""
    num_points: int = 60_000
    """points (and normals) sampled on S for Stage II's Chamfer loss (the official config: 60k)."""
    scalp_distance: float = 0.07
    """scalp cut: scalp vertices of the head fit where f_hair < this, unit frame (the official
    cut_scalp.py: 0.07, in its NeuS unit sphere); converted to scene units by the sphere radius."""
    seed: int = 0
    """seed of the point sampling."""

    def validate(self) -> None:
        """Raise ValueError naming the config key of a bad value."""
        def bad(key: str, why: str) -> None:
            raise ValueError(f"config key 'surface.{key}': {why}")

        if self.keep_faces not in ("all", "any"):
            bad("keep_faces", f"'all' or 'any', got {self.keep_faces!r}")
        if self.remesh not in ("cluster", "none"):
            bad("remesh", f"'cluster' or 'none', got {self.remesh!r}")
        if self.min_views < 0:
            bad("min_views", f"must be >= 0, got {self.min_views}")
        if self.top_cameras < 0 or self.top_cameras > len(self.top_elevations_deg):
            bad("top_cameras", f"must be in [0, {len(self.top_elevations_deg)}] (one elevation each in "
                               f"top_elevations_deg), got {self.top_cameras}")
        if any(not 0.0 < e < 180.0 for e in self.top_elevations_deg):
            bad("top_elevations_deg", f"elevations in (0, 180) degrees, got {list(self.top_elevations_deg)}")
        if not self.top_distance > 1.0:
            bad("top_distance", f"must be > 1 (outside the unit sphere), got {self.top_distance}")
        if self.top_image_size < 16:
            bad("top_image_size", f"must be >= 16, got {self.top_image_size}")
        if self.occlusion_eps < 0:
            bad("occlusion_eps", f"must be >= 0, got {self.occlusion_eps}")
        if self.target_vertices < 100:
            bad("target_vertices", f"must be >= 100, got {self.target_vertices}")
        if not 0 < self.target_tolerance < 0.5:
            bad("target_tolerance", f"must be in (0, 0.5), got {self.target_tolerance}")
        if self.num_points < 1:
            bad("num_points", f"must be >= 1, got {self.num_points}")
        if self.min_component_faces < 0:
            bad("min_component_faces", f"must be >= 0, got {self.min_component_faces}")
        if not self.scalp_distance > 0:
            bad("scalp_distance", f"must be > 0, got {self.scalp_distance}")


PREVIEW = SurfaceConfig()
TEST = replace(PREVIEW, target_vertices=1500, num_points=5000, top_image_size=128, min_component_faces=4)
# The official pipeline (extract_visible_surface.py, cut_scalp.py, the Stage II config): > 2 views,
# 3 top cameras at distance 2 (H3DS), a manual remesh to about 10k vertices, 60k Chamfer points,
# the scalp cut at 0.07. The preview / test choices of min_views, keep_faces, occlusion_eps and
# remesh were measured against these (benchmarks/reports/surface_visibility.md).
PAPER = replace(PREVIEW, top_image_size=2160, min_views=2, keep_faces="all", occlusion_eps=0.5, remesh="cluster")

PROFILES = {"test": TEST, "preview": PREVIEW, "paper": PAPER}
for _c in PROFILES.values():
    _c.validate()
