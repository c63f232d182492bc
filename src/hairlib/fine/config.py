"""Typed config of Stage II (strand fitting), its profiles and the named methods of the ablation table.

Distances inside the losses are in *unit-sphere units* (the scene's NeuS normalisation,
``scene.scale_mat``), as in the official code, so that the supplement's weights keep their meaning:
positions are divided by the bounding sphere's radius before L_vol, L_chm and the L_orient
threshold are evaluated. Everything written to disk is in metres.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

RenderMode = Literal["soft", "hard"]
MaskSource = Literal["input", "refined"]
OrientScale = Literal["fixed", "reliability"]


@dataclass(frozen=True)
class LossConfig:
    """Which terms of L_fine are on, and their weights (supplement, "Fine strand-based reconstruction")."""

    vol: bool = True
    """L_vol: mean relu(f_hair(p))^2 over strand points (points 2..L)."""
    chm: bool = True
    """L_chm: one-way Chamfer (squared distances) from K points of S to the nearest strand points."""
    orient: bool = True
    """L_orient: mean 1 - |b . beta(p)| over strand points near S."""
    silhouette: bool = True
    """L_mask: L1 between the rendered hair silhouette and the hair mask of one training view."""
    rgb: bool = True
    """L_rgb: masked L1 between the neural render and the image of that view."""
    prior: bool = True
    """L_prior: the diffusion prior's L_diff on random 32 x 32 sub-samplings of Z_geom."""
    length: bool = True
    """L_len (ours, not in the paper): mean relu(strand length - l_max)^2, l_max the longest plausible
    strand of Stage I's hair volume (``FineConfig.max_length_factor``; hairlib.fine.losses)."""
    w_vol: float = 1.0
    w_chm: float = 1.0
    w_orient: float = 0.1
    """0.01 in the supplement (the ``paper`` profile). Preview fits 500 iterations, not 100k, and at 0.01
    L_orient loses to the other terms: the straight subject's F(3/30) was 28.2 at 0.01 and 34.4 at 0.1
    (the curly one 33.4 and 30.3; its Stage I beta is 59 deg off, benchmarks/reports/fine_study/).
    With L_len as well: 56.9 straight, 27.2 curly (benchmarks/reports/make_run_preview_906985b/). On the
    Stage I of 28bf883 with w_prior 1e-4: straight 55.4 at 0.1 and 21.4 at 0.01, curly 27.6 and 34.2
    (benchmarks/reports/fine_ablation/). ``orient_scale`` scales it by Stage I's beta reliability."""
    orient_scale: OrientScale = "fixed"
    """'fixed': w_orient as given (every profile's default). 'reliability': w_orient x min(1, rho /
    orient_rho_full), rho = 1 - (Stage I's final L_dir) / (pi/4), read from ``coarse/metrics.json``
    (hairlib.fine.reliability); a Stage I without an L_dir curve (the oracle) keeps w_orient.
    'reliability' was preview's default until L_rgb was normalised per hair pixel; why it no longer is:
    benchmarks/reports/fine_ablation/README.md, "L_rgb per hair pixel"."""
    orient_rho_full: float = 0.3
    """the reliability rho that earns the full w_orient (our straight subject: 0.31-0.39; curly 0.03-0.11)."""
    w_silhouette: float = 1e-5
    """the official code's silhouette weight (lambda_render * lambda_mask = 1e-3 * 1e-2)."""
    w_rgb: float = 1e-3
    """the supplement's weight, on L_rgb normalised as the official code does (per hair pixel, summed over
    the colour channels: hairlib.fine.render_loss.masked_l1)."""
    w_prior: float = 1e-4
    """1e-3 in the supplement (the ``paper`` profile). Our preview prior's samples were 0.76 of the
    training hairstyles' length (benchmarks/reports/prior_realism.md; the d777f67 prior's: 1.05x, but 1.27x
    as curly and 2.75 % of points inside the bust, prior_realism_d777f67.md), and at 1e-3 L_prior pulls
    the fit toward them. On this session's Stage I, F(3/30) was straight 47.3 at 1e-3, 55.4 at 1e-4 and 63.3
    without the prior; curly 29.1 / 27.6 / 26.3 (benchmarks/reports/fine_ablation/)."""
    w_length: float = 1.0
    w_code: float = 0.0
    """weight of L_code (ours, not in the paper): mean ||z||^2 / C of the codes the decoder reads this
    iteration, the strand VAE's own N(0, I) prior on z (hairlib.fine.losses.loss_code); on where > 0.
    0: off (the default). Stage II's fitted codes end 2-2.7x farther from the origin than the codes of
    the subject's own strands (benchmarks/reports/fine_ablation/code_stats_d777f67.json), but the code 0
    decodes to a 1.8 cm strand, and w_code 1e-3 shortened the straight fit's strands: F(3/30) 33.2
    against 38.2 at the same seed (benchmarks/reports/fine_ablation/README.md)."""


@dataclass(frozen=True)
class FineConfig:
    """Stage II sizes and switches. Defaults are the ``preview`` profile."""

    losses: LossConfig = LossConfig()
    """loss switches and weights."""
    render_mode: RenderMode = "soft"
    """'soft': the soft rasteriser (this paper); 'hard': hard rasterisation, gradients to the nearest
    face only (the Neural Strands render loss, method ``render_ns``)."""
    texture_resolution: int = 256
    """R of the R x R latent textures over scalp UV (256 in the paper; the prior needs R = 8 x 32)."""
    geometry_channels: int = 64
    """channels of Z_geom (= the strand VAE's code size)."""
    appearance_channels: int = 16
    """channels of Z_app (the neural renderer's descriptors)."""
    pe_frequencies: int = 6
    """positional encoding of the constant UV grid: sin/cos at 2^0..2^(F-1) (6 in the paper)."""
    unet_width: int = 16
    """channels of the texture U-Net's first level (doubled per level)."""
    unet_levels: int = 3
    """down-sampling levels of the texture U-Net."""
    unet_input_resolution: int = 64
    """the U-Net runs on an S x S grid and its output is bilinearly up-sampled to R (S = R: no up-sampling)."""
    num_roots: int = 100_000
    """fixed roots sampled once over the scalp faces (area-uniform)."""
    strands_per_iter: int = 1900
    """N strands decoded per iteration, spread evenly over the scalp faces."""
    iterations: int = 500
    """optimisation steps (500 in preview: 1.7 s each at the start of a fit and 2-3 s later on the 2-core
    CPU, 17-25 minutes a job; benchmarks/reports/fine_iteration_preview.md)."""
    lr: float = 3e-4
    """Adam learning rate (1e-3 in the paper; 3e-4 in preview, where 1e-3 made the straight fit oscillate
    and F(3/30) was 18.8 / 29.4 against 28.2 / 33.4 with 3e-4 on the straight / curly subjects:
    benchmarks/reports/make_run_preview_fc1ec0c/README.md)."""
    milestones: tuple[int, ...] = ()
    """MultiStepLR milestones: the paper's 40k / 60k / 80k of 100k in ``paper``; none in preview, whose
    500 steps end long before the fit converges (L_chm still halves every 50 steps at step 300), so a
    decay only stops it early. The scaled 200 / 300 / 400 left the straight ``geom`` fit at F(3/30)
    55.8 where no decay reaches 75.4, same seed (benchmarks/reports/fine_ablation/README.md, "No
    learning-rate decay in preview")."""
    gamma: float = 0.5
    chamfer_points: int = 10_000
    """K points of S per iteration for L_chm."""
    orient_threshold: float = 0.001
    """strand points whose squared distance to S is below this (unit-sphere units^2) enter L_orient."""
    max_length_factor: float = 2.2
    """l_max of L_len = this x the distance from the scalp within which ``extent_quantile`` of f_hair's
    inside lies (the longest ground-truth strand is 2.2x that extent on our synthetic subjects)."""
    extent_quantile: float = 0.9
    """quantile of the hair volume's distances to the scalp that defines its extent (below 1: floaters
    of Stage I's volume far from the head do not count)."""
    prior_samples: int = 8
    """random 32 x 32 sub-samplings of Z_geom per L_prior evaluation (32 in the paper; 8 in preview:
    1.28 against 1.55 s per iteration, benchmarks/reports/fine_iteration_prior_samples.json)."""
    prior_start: int = 0
    """first iteration with L_prior."""
    render_start: int = 0
    """first iteration with L_render."""
    render_resolution: int = 128
    """longest image side of the render loss, pixels (512 in the paper)."""
    mask_source: MaskSource = "input"
    """hair masks of the render loss (L_mask's target, L_rgb's weight): "input" reads
    ``results/{subject}/masks/hair/NNN.png`` (rule masks); "refined" reads
    ``results/{subject}/coarse/masks_refined/hair/NNN.png``, the masks Stage I's surfaces render in
    every view (``CoarseConfig.write_refined_masks``, issue #15), which repair mask errors the views
    disagree on (benchmarks/reports/masks/coarse_masks_synthetic_s1.md)."""
    render_strands: int = 600
    """of the N strands of an iteration, how many are rendered (all 1900 in the paper)."""
    strand_width: float = 0.001
    """hair-quad width, metres (the official quads: +-0.0005 scene units)."""
    export_strands: int = 65_536
    """strands decoded from the scalp texels at export (up to 65k, the texels on the scalp)."""
    bust_trim_depth: float = 0.002
    """exported strands are cut at their first point deeper than this inside f_bust, metres."""
    length_trim: bool = True
    """exported strands (every method, baselines too) are cut at the longest strand the hair volume
    makes plausible: ``max_length_factor`` x the ``extent_quantile`` extent of f_hair from the scalp
    texels (:func:`hairlib.fine.losses.plausible_max_length`). L_len only penalises strands beyond it;
    the 24ef777 make run's fits had 6 % (straight) and 14 % (curly) of their strands beyond it, its
    ``prior_sample`` 95 % on the curly subject (benchmarks/reports/make_run_preview_4035f9a/README.md)."""
    compile_decoder: bool = True
    """run the frozen strand decoder G of the training iterations through ``torch.compile`` (export
    decodes eagerly). At preview on the 2-core CPU: 1.82 / 2.14 s per iteration against 2.22 / 2.42
    eager, in two interleaved rounds (benchmarks/reports/fine_profile/compile_decoder.json). Off in
    the test profile, where the compile would outweigh its few iterations."""
    checkpoint_every: int = 100
    log_every: int = 10
    seed: int = 0

    def validate(self) -> None:
        if self.texture_resolution % 8 or self.texture_resolution < 32:
            raise ValueError(f"config key 'fine.texture_resolution': {self.texture_resolution} must be a multiple of 8, >= 32")
        if self.texture_resolution % self.unet_input_resolution:
            raise ValueError(f"config key 'fine.unet_input_resolution': {self.unet_input_resolution} must divide "
                             f"texture_resolution {self.texture_resolution}")
        if self.unet_input_resolution % (2 ** self.unet_levels):
            raise ValueError(f"config key 'fine.unet_levels': 2^{self.unet_levels} must divide unet_input_resolution "
                             f"{self.unet_input_resolution}")
        for k in ("iterations", "strands_per_iter", "num_roots", "chamfer_points", "prior_samples",
                  "checkpoint_every", "log_every", "export_strands", "render_resolution", "render_strands"):
            if getattr(self, k) < 1:
                raise ValueError(f"config key 'fine.{k}': {getattr(self, k)} must be >= 1")
        if self.max_length_factor <= 0:
            raise ValueError(f"config key 'fine.max_length_factor': {self.max_length_factor} must be > 0")
        if not 0 < self.extent_quantile <= 1:
            raise ValueError(f"config key 'fine.extent_quantile': {self.extent_quantile} must lie in (0, 1]")
        if self.losses.orient_scale not in ("fixed", "reliability"):
            raise ValueError(f"config key 'fine.losses.orient_scale': {self.losses.orient_scale!r} must be 'fixed' or 'reliability'")
        if self.losses.orient_rho_full <= 0:
            raise ValueError(f"config key 'fine.losses.orient_rho_full': {self.losses.orient_rho_full} must be > 0")
        if self.strands_per_iter > self.num_roots:
            raise ValueError(f"config key 'fine.strands_per_iter': {self.strands_per_iter} > num_roots {self.num_roots}")


EXPORT_ONLY_FIELDS: tuple[str, ...] = ("export_strands", "bust_trim_depth", "length_trim")
"""FineConfig fields read only after training, when the strands are decoded and exported: they are not
part of the training run's key, so changing one re-exports from the finished checkpoint."""


def training_config(cfg: FineConfig) -> FineConfig:
    """``cfg`` with the :data:`EXPORT_ONLY_FIELDS` set to the preview defaults: the config a training
    run's key and checkpoints record, so two configs that differ only in how they export share one run."""
    default = FineConfig()
    return dataclasses.replace(cfg, **{k: getattr(default, k) for k in EXPORT_ONLY_FIELDS})


PROFILES = {
    "test": FineConfig(texture_resolution=64, unet_width=8, unet_levels=2, unet_input_resolution=32,
                       num_roots=4000, strands_per_iter=200, iterations=30, milestones=(12, 18, 24),
                       chamfer_points=1000, prior_samples=2, render_resolution=48, render_strands=100, export_strands=1000,
                       checkpoint_every=10, log_every=5, compile_decoder=False),
    "preview": FineConfig(),
    "paper": FineConfig(losses=LossConfig(w_orient=0.01, w_prior=1e-3, orient_scale="fixed"), unet_width=32, unet_levels=4, unet_input_resolution=256, iterations=100_000,
                        milestones=(40_000, 60_000, 80_000), prior_samples=32, lr=1e-3, render_resolution=512, render_strands=1900, checkpoint_every=5000,
                        log_every=100, strand_width=0.001),
}

_GEOM = dict(silhouette=False, rgb=False, prior=False)

#: Named methods: rows of the paper's Table 1 and its supplement table (overrides of ``losses`` and
#: ``render_mode``). Baselines with no learning (``prior_sample``, ``field_trace``) are in BASELINES.
METHODS: dict[str, dict] = {
    "geom": {"losses": dict(_GEOM)},
    "geom_no_chm": {"losses": dict(_GEOM, chm=False)},
    "geom_no_vol": {"losses": dict(_GEOM, vol=False)},
    "geom_no_orient": {"losses": dict(_GEOM, orient=False)},
    "render_ns": {"losses": dict(_GEOM, silhouette=True, rgb=True), "render_mode": "hard"},
    "rgb": {"losses": dict(_GEOM, rgb=True)},
    "mask": {"losses": dict(_GEOM, silhouette=True)},
    "fine_no_rgb": {"losses": dict(rgb=False)},
    "fine_no_prior": {"losses": dict(prior=False)},
    "fine": {},
}
BASELINES = ("prior_sample", "field_trace")
ALL_METHODS = tuple(METHODS) + BASELINES


def method_config(base: FineConfig, method: str) -> FineConfig:
    """``base`` with the loss switches of ``method`` applied (other fields, e.g. weights, kept)."""
    from hairlib.stage_config import override

    if method in BASELINES:
        return base
    if method not in METHODS:
        raise ValueError(f"fine method {method!r}: unknown; choose one of {list(ALL_METHODS)}")
    spec = METHODS[method]
    out = base
    if "losses" in spec:
        out = dataclasses.replace(out, losses=dataclasses.replace(base.losses, **spec["losses"]))
    rest = {k: v for k, v in spec.items() if k != "losses"}
    return override(out, rest, f"fine method {method}") if rest else out


def uses_render(cfg: FineConfig) -> bool:
    return cfg.losses.silhouette or cfg.losses.rgb
