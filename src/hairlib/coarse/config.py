"""Stage I's typed config (:class:`CoarseConfig`) and its three profiles.

Lengths marked "unit frame" are in NeuS's normalised frame, where the scene's bounding sphere
(``scale_mat``) is the unit sphere: X_unit = (X_world - centre) / radius. Everything Stage I writes
is converted back to the world frame in metres.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

Backend = Literal["grid", "mlp", "oracle"]


@dataclass(frozen=True)
class CoarseConfig:
    """Stage I settings. Defaults are the ``preview`` values (16 views at 256 px, 2 CPU cores)."""

    backend: Backend = "grid"
    """'grid' (dense voxel grids, DVGO/Voxurf style, fast on a CPU), 'mlp' (the paper's networks)
    or 'oracle' (SDFs from the synthetic ground truth, hairlib.coarse.oracle, for Stage II work)."""
    device: str = "auto"
    """torch device (hairlib.device.resolve_device)."""
    seed: int = 0
    """seed of every random draw (rays, head samples, initialisation)."""

    # ------------------------------------------------------------------ schedule
    iterations: int = 600
    """optimisation steps."""
    images_per_batch: int = 16
    """views drawn per step (the paper: 32)."""
    rays_per_image: int = 64
    """rays per drawn view (the paper: 32); rays per step = images_per_batch x rays_per_image."""
    lr: float = 5e-4
    """Adam learning rate of the networks (mlp backend, colour MLP; the paper: 5e-4)."""
    lr_grid: float = 0.02
    """Adam learning rate of the voxel grids (grid backend), unit-frame SDF per step."""
    warmup: int = 50
    """linear learning-rate warm-up steps (the paper: 5000)."""
    lr_final: float = 0.05
    """cosine decay ends at lr x lr_final (the paper: 0.05)."""
    cos_anneal: int = 200
    """steps over which NeuS's cosine annealing ratio goes 0 -> 1 (0: off from the start)."""

    # ------------------------------------------------------------------ sampling
    n_samples: int = 24
    """uniform samples per ray (the paper: 64)."""
    n_importance: int = 24
    """importance samples per ray, over ``up_sample_steps`` steps (the paper: 64)."""
    up_sample_steps: int = 2
    """hierarchical up-sampling steps on the blended opacity of both SDFs (the paper: 4)."""
    chunk: int = 2048
    """rays per chunk when rendering images (bounds memory at any image size)."""
    carve: bool = True
    """skip empty space: rays are marched only through the visual hull of the (dilated)
    person masks (grid backend and mlp alike)."""
    carve_resolution: int = 64
    """resolution of the visual-hull occupancy grid."""
    carve_dilate_px: int = 3
    """person masks are dilated by this many pixels before carving."""

    bound_scale: float = 1.4
    """the reconstructed volume is the scene's bounding sphere (scale_mat) scaled by this; the
    sphere itself holds head and hair only, so bust pixels below it (shoulders) are never
    reconstructed (on a 16-view synthetic subject 17-43 % of the held-out views' bust pixels lie
    outside it); metrics.json reports IoU over all pixels and over the pixels inside the volume.
    1.4 against 1.0 on the 8-view 64 px synthetic subject, test sizes, 300 steps: held-out hair IoU
    0.825 -> 0.861, bust 0.579 -> 0.723. The paper profile keeps the scene's sphere (1.0)."""

    # ------------------------------------------------------------------ grid backend
    grid_res: tuple[int, ...] = (48, 128)
    """SDF grid resolutions, coarse to fine (grid backend). Preview ends at 128 (4.3 mm voxels in the
    synthetic subjects' cube, 5.7 mm at 96): the visible surface and the coverage gain far more than the
    masks lose, for about twice the training time (benchmarks/reports/coarse_study/README.md)."""
    grid_upsample_at: tuple[float, ...] = (0.3,)
    """fractions of ``iterations`` at which the grids move to the next resolution."""
    feature_dim: int = 8
    """feature channels per SDF (grid backend; the mlp backend uses ``mlp_feature``)."""
    feature_res: int = 32
    """resolution of the feature and orientation grids (grid backend)."""
    colour_hidden: int = 64
    """hidden width of the grid backend's colour MLP."""
    colour_layers: int = 2
    """hidden layers of the grid backend's colour MLP."""
    bust_init: Literal["sphere", "head"] = "head"
    """initial f_bust of the grid backend: 'head', the signed distance to the fitted head mesh (the
    mesh L_head pulls f_bust towards; training refines it from the images), or 'sphere' of radius
    0.9 ``init_radius``. The mlp backend always starts from its geometric initialisation (a sphere)."""
    w_tv: float = 0.01
    """total-variation smoothness of the f_hair grid (grid backend only; not in the paper)."""
    w_tv_bust: float = 1.0
    """the same for the f_bust grid: a bust is far smoother than hair. Straight subject, preview, with
    ``bust_init: head``: 0.01 / 0.1 / 1.0 give bust Chamfer 10.4 (7.5 with the head prior outside the
    domain) / 6.1 / 5.9 mm (benchmarks/reports/coarse_study/README.md)."""

    # ------------------------------------------------------------------ mlp backend (the paper)
    mlp_hidden: int = 256
    mlp_layers: int = 8
    mlp_skip: int = 4
    pe_hair: int = 8
    """positional-encoding harmonics of f_hair (the paper: 8)."""
    pe_bust: int = 6
    """positional-encoding harmonics of f_bust (the paper: 6)."""
    pe_view: int = 4
    """harmonics of the view direction in the colour MLP (NeuS: 4)."""
    mlp_feature: int = 256
    colour_mlp_hidden: int = 256
    colour_mlp_layers: int = 4
    init_radius: float = 0.5
    """radius of the initial sphere of both SDFs (geometric initialisation), unit frame."""
    init_inv_s: float = 20.0
    """initial NeuS sharpness s (learned, as exp(10 v))."""
    inv_s_floor_end: float = 200.0
    """s is kept above a floor rising geometrically from ``init_inv_s`` to this value over training
    (short CPU schedules: s learned alone stays near its start for hundreds of steps and leaves the
    surfaces translucent); 0 disables the floor (the paper profile: s learned only, as NeuS)."""

    # ------------------------------------------------------------------ losses (supplement weights)
    w_color: float = 1.0
    w_mask: float = 0.1
    w_eikonal: float = 0.1
    w_head: float = 0.1
    w_dir: float = 0.1
    head_gamma: float = 100.0
    """gamma of exp(-gamma |f_bust|) off the head mesh, per unit-frame length."""
    head_samples: int = 512
    """head-mesh surface samples per step."""
    sphere_trace_steps: int = 20
    """sphere-tracing steps of f_hair for L_dir (the official code: 20)."""
    dir_start: float = 0.2
    """fraction of ``iterations`` after which L_dir is on (the surface must exist first)."""

    # ------------------------------------------------------------------ cameras
    refine_cameras: bool = False
    """learn BARF-style pose corrections (video subjects; off for synthetic and H3DS)."""
    refine_until: float = 0.5
    """fraction of ``iterations`` during which pose corrections are learned (then frozen)."""
    lr_pose: float = 1e-3
    """Adam learning rate of the pose corrections (axis-angle rad, unit-frame translation)."""

    # ------------------------------------------------------------------ views
    holdout: tuple[int, ...] = (2, 10)
    """view indices held out of training for validation renders and IoU."""
    min_views: int = 4
    """fewer usable training views than this stops the subject with a ValueError."""

    # ------------------------------------------------------------------ outputs
    export_resolution: int = 128
    """resolution of the exported SDF grids and marching-cubes meshes (the paper: 256)."""
    export_domain: bool = True
    """exported grids are empty (f >= one voxel) outside the domain training sees: the unit sphere
    and, with ``carve``, the visual hull (hairlib.coarse.cleanup). Not part of the training run's key."""
    min_component_hair: float = 0.01
    """exported f_hair keeps the connected interior components of at least this fraction of the
    largest one's volume (0: all); the rest become empty (hairlib.coarse.cleanup). Not part of the
    training run's key."""
    min_component_bust: float = 1.0
    """the same for f_bust (1.0: the largest component only: the bust is one solid)."""
    bust_extent: Literal["domain", "head"] = "head"
    """the box the exported f_bust (``bust_sdf.npz``, ``bust.ply``) covers: 'domain', the reconstruction
    cube only; 'head', the cube grown (same voxel size) to hold the fitted head mesh's box as well, with
    f_bust there the head mesh's signed distance, the prior f_bust starts from and keeps wherever no
    ray reaches. The cube of head and hair cuts the shoulders off, while the images show them (the GT
    oracle's bust grid covers the whole GT bust too). Needs ``backend: grid`` with ``bust_init: head``,
    so that the trained grid meets the prior at the cube's faces. Not part of the training run's key."""
    render_stride: int = 1
    """validation renders every ``render_stride`` pixels."""
    checkpoint_every: int = 100
    log_every: int = 50
    val_every: int = 0
    """held-out IoU every this many steps into metrics.json's curve (0: only at the end)."""
    write_refined_masks: bool = True
    """write ``coarse/masks_refined/{hair,bust,person}/NNN.png`` and ``summary.json``: the masks the
    final meshes render in every view of the scene, first hit of each camera ray (hairlib.coarse.
    refined_masks), for Stage II's ``FineConfig.mask_source = "refined"`` (issue #15). Costs one
    embree ray per pixel and view (16 views of 256 px: about 1 M rays, a second or two on a CPU).
    Not part of the training run's key: turning it off or on does not retrain."""
    refined_mask_stride: int = 1
    """refined masks cast one ray through the centre of each s x s pixel block and copy it to the
    block (nearest up-sampling to the mask size; cost / s^2); 1: one ray per pixel."""

    def validate(self) -> None:
        """Raise ValueError naming the config key of a bad value."""
        def bad(key: str, why: str) -> None:
            raise ValueError(f"config key 'coarse.{key}': {why}")

        for key in ("iterations", "images_per_batch", "rays_per_image", "n_samples", "chunk", "feature_dim",
                    "feature_res", "colour_hidden", "mlp_hidden", "mlp_layers", "export_resolution", "min_views",
                    "checkpoint_every", "log_every", "render_stride", "sphere_trace_steps", "carve_resolution",
                    "refined_mask_stride"):
            if int(getattr(self, key)) < 1:
                bad(key, f"must be >= 1, got {getattr(self, key)}")
        if self.n_importance < 0 or self.up_sample_steps < 0:
            bad("n_importance", "n_importance and up_sample_steps must be >= 0")
        if self.n_importance and (self.up_sample_steps == 0 or self.n_importance % self.up_sample_steps):
            bad("n_importance", f"{self.n_importance} must be a positive multiple of up_sample_steps "
                                f"({self.up_sample_steps})")
        if not self.grid_res or any(r < 4 for r in self.grid_res):
            bad("grid_res", f"needs at least one resolution >= 4, got {list(self.grid_res)}")
        if list(self.grid_res) != sorted(self.grid_res):
            bad("grid_res", f"resolutions go coarse to fine, got {list(self.grid_res)}")
        if len(self.grid_upsample_at) != len(self.grid_res) - 1:
            bad("grid_upsample_at", f"needs {len(self.grid_res) - 1} fraction(s) for grid_res {list(self.grid_res)}")
        if any(not 0 < f < 1 for f in self.grid_upsample_at) or list(self.grid_upsample_at) != sorted(self.grid_upsample_at):
            bad("grid_upsample_at", f"fractions in (0, 1), increasing, got {list(self.grid_upsample_at)}")
        for key in ("lr", "lr_grid", "lr_pose", "init_inv_s", "head_gamma", "init_radius", "bound_scale"):
            if not getattr(self, key) > 0:
                bad(key, f"must be > 0, got {getattr(self, key)}")
        if self.inv_s_floor_end < 0:
            bad("inv_s_floor_end", f"must be >= 0, got {self.inv_s_floor_end}")
        for key in ("lr_final", "refine_until", "dir_start", "min_component_hair", "min_component_bust"):
            if not 0 <= getattr(self, key) <= 1:
                bad(key, f"must be in [0, 1], got {getattr(self, key)}")
        for key in ("w_color", "w_mask", "w_eikonal", "w_head", "w_dir", "w_tv", "w_tv_bust"):
            if getattr(self, key) < 0:
                bad(key, f"loss weight must be >= 0, got {getattr(self, key)}")
        if any(h < 0 for h in self.holdout) or len(set(self.holdout)) != len(self.holdout):
            bad("holdout", f"distinct view indices >= 0, got {list(self.holdout)}")
        if self.val_every < 0 or (self.val_every and self.val_every % self.log_every):
            bad("val_every", f"must be 0 or a multiple of log_every ({self.log_every}), got {self.val_every}")
        if self.bust_extent not in ("domain", "head"):
            bad("bust_extent", f"'domain' or 'head', got {self.bust_extent!r}")
        if self.bust_extent == "head" and (self.backend != "grid" or self.bust_init != "head"):
            bad("bust_extent", f"'head' needs backend 'grid' and bust_init 'head' (got {self.backend!r}, "
                               f"{self.bust_init!r}): elsewhere f_bust does not meet the head prior at the cube's faces")
        if self.mlp_skip < 0 or self.mlp_skip >= self.mlp_layers:
            bad("mlp_skip", f"must be in [0, mlp_layers), got {self.mlp_skip}")

    @property
    def rays_per_step(self) -> int:
        return self.images_per_batch * self.rays_per_image

    def s_floor_at(self, step: int) -> float:
        """The lower bound on NeuS's s at step ``step`` (0 when ``inv_s_floor_end`` is 0)."""
        if self.inv_s_floor_end <= 0:
            return 0.0
        f = min(max(step / max(self.iterations - 1, 1), 0.0), 1.0)
        return float(self.init_inv_s * (self.inv_s_floor_end / self.init_inv_s) ** f)

    def grid_res_at(self, step: int) -> int:
        """The SDF grid resolution in force at optimisation step ``step`` (0-based)."""
        level = sum(step >= int(round(f * self.iterations)) for f in self.grid_upsample_at)
        return int(self.grid_res[level])


PREVIEW = CoarseConfig()
CoarseConfig.validate(PREVIEW)

TEST = replace(
    PREVIEW, iterations=60, images_per_batch=4, rays_per_image=32, n_samples=16, n_importance=8, up_sample_steps=1,
    warmup=5, cos_anneal=20, grid_res=(16, 24), grid_upsample_at=(0.5,), feature_dim=4, feature_res=16,
    colour_hidden=16, colour_layers=1, head_samples=64, sphere_trace_steps=8, holdout=(1,), min_views=2, inv_s_floor_end=60.0,
    export_resolution=32, render_stride=2, checkpoint_every=20, log_every=10, carve_resolution=24,
    mlp_hidden=32, mlp_layers=4, mlp_skip=2, mlp_feature=16, colour_mlp_hidden=32, colour_mlp_layers=2,
    pe_hair=4, pe_bust=3,
)

# The paper (supplement "Coarse volumetric reconstruction"; official code: 1024 rays = 32 images x 32 rays,
# 64 + 64 samples with 4 up-sampling steps, Adam 5e-4, 5k warm-up, cosine decay to 0.05, 300k steps
# (500k for H3DS), validation meshes at 256^3).
PAPER = replace(
    PREVIEW, backend="mlp", iterations=300_000, images_per_batch=32, rays_per_image=32, n_samples=64,
    n_importance=64, up_sample_steps=4, warmup=5000, cos_anneal=50_000, lr=5e-4, export_resolution=256,
    checkpoint_every=5000, log_every=500, val_every=25_000, carve=False, grid_res=(96, 256),
    grid_upsample_at=(0.2,), feature_res=128, feature_dim=12, colour_hidden=128, colour_layers=3,
    head_samples=4096, dir_start=0.0, holdout=(), render_stride=1, chunk=4096, inv_s_floor_end=0.0, bound_scale=1.0,
    bust_extent="domain",
)

PROFILES = {"test": TEST, "preview": PREVIEW, "paper": PAPER}
for _c in PROFILES.values():
    _c.validate()


def config_from_dict(data: dict) -> CoarseConfig:
    """A :class:`CoarseConfig` from :func:`hairlib.stage_config.config_dict` output (the rule's params)."""
    from hairlib.stage_config import override

    d = {k: v for k, v in data.items() if k != "__config__"}
    if data.get("__config__", "CoarseConfig") != "CoarseConfig":
        raise ValueError(f"coarse: expected a CoarseConfig dict, got {data.get('__config__')!r}")
    return override(CoarseConfig(), d, "coarse")
