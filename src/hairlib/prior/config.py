"""Typed configs of the hair-prior stages, one instance per profile (rules ``strand_dataset``,
``strand_vae``, ``hairstyle_textures``, ``diffusion_prior``).

Defaults are the ``preview`` values. The values are the measured ones of the shipped runs (the
measurements behind them: benchmarks/reports/vae_preview_sweep.md, vae_preview_compiled.md,
diffusion_preview_*.md); changing one changes the trained prior. This module imports only
``dataclasses`` and :mod:`hairlib.prior.augment` (numpy), so the workflow reads it at parse time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from hairlib.prior.augment import AugmentConfig

#: light augmentation of the test and preview VAE profiles
AUG_LIGHT = AugmentConfig(p_flip=0.5, p_rotate=0.5, rotate_max_deg=30.0, p_stretch=0.2, p_curl=0.1, p_cut=0.2)


# ------------------------------------------------------------------------ strand dataset
@dataclass(frozen=True)
class StrandDatasetConfig:
    """Training strands of the strand VAE (``hairlib.prior.dataset.build_strand_dataset``)."""

    num_hairstyles: int = 343
    """procedural hairstyles to grow (the paper: 343 USC-HairSalon hairstyles), or at most this many
    USC files when ``usc_dir`` is set (0: all)."""
    strands_per_hairstyle: int = 200
    """strands drawn from each hairstyle (the paper: 10,000)."""
    usc_dir: str | None = None
    """folder of USC-HairSalon ``.data`` files to train on instead of procedural hairstyles
    (config key ``prior.usc_dir``)."""
    usc_scale: float = 1.0
    """factor turning USC-HairSalon coordinates into metres in the template head's frame
    (config key ``prior.usc_scale``)."""
    seed: int = 0
    """seed of the hairstyles and the strand draw (the workflow sets the global ``seed``)."""

    def validate(self) -> None:
        if self.num_hairstyles < 0 or self.strands_per_hairstyle < 1:
            raise ValueError("config key 'prior': num_hairstyles must be >= 0 and strands_per_hairstyle >= 1")
        if not self.usc_scale > 0:
            raise ValueError(f"config key 'prior.usc_scale': must be > 0, got {self.usc_scale!r}")


DATASET_PROFILES: dict[str, StrandDatasetConfig] = {
    "test": StrandDatasetConfig(num_hairstyles=9, strands_per_hairstyle=40),
    "preview": StrandDatasetConfig(num_hairstyles=343, strands_per_hairstyle=200),
    "paper": StrandDatasetConfig(num_hairstyles=343, strands_per_hairstyle=10000),
}


# ------------------------------------------------------------------------ strand VAE
@dataclass(frozen=True)
class VAEModelConfig:
    """Sizes of the strand VAE (keys of ``hairlib.prior.vae.DEFAULT_MODEL``, which holds the rest)."""

    enc_block: Literal["basic", "bottleneck"] = "basic"
    """ResNet block of the 1D encoder."""
    enc_layers: tuple[int, ...] = (1, 1, 1)
    """blocks per encoder stage."""
    enc_widths: tuple[int, ...] = (16, 32, 64)
    """channels per encoder stage."""
    dec_layers: int = 4
    """SIREN decoder layers."""
    dec_width: int = 64
    """SIREN decoder width."""
    enc_norm: Literal["batch", "group", "none"] = "none"
    """encoder normalisation (``hairlib.prior.vae``: 'none' for the preview encoder)."""


@dataclass(frozen=True)
class StrandVAEConfig:
    """Training of the strand VAE (``hairlib.prior.train_vae``; supplement, "Hair strand parametric model")."""

    model: VAEModelConfig = field(default_factory=VAEModelConfig)
    """network sizes."""
    steps: int = 18000
    """optimisation steps."""
    batch: int = 64
    """strands per step."""
    lr: float = 2e-3
    """peak learning rate of the decoder (Adam; the paper: 1e-4)."""
    lr_min: float = 1e-5
    """learning rate at the end of the cosine annealing."""
    warmup: int = 500
    """linear warm-up steps."""
    decay_frac: float = 1.0
    """share of the run the cosine spans after a constant phase (1: the whole run)."""
    enc_lr_mult: float = 1.0
    """encoder learning rate over the decoder's."""
    grad_clip: float | None = None
    """gradient-norm clip (None: off; clipping at 10 slowed the preview's early steps ~10x)."""
    compile: bool = True
    """run the loss (forward and backward) through ``torch.compile``."""
    ckpt_every: int = 1000
    """steps between checkpoints."""
    keep: int = 2
    """checkpoints kept."""
    holdout_every: int = 20
    """every holdout_every-th hairstyle is held out (never trained on) for the report."""
    augment: AugmentConfig = field(default_factory=lambda: AUG_LIGHT)
    """strand augmentations (``hairlib.prior.augment``)."""
    aug_prob: float = 0.5
    """share of each batch that is augmented."""
    with_curvature: bool = True
    """False sets lambda_c = 0 (the paper's curvature ablation)."""
    guard_every: int = 50
    """steps between the divergence guard's checks (NaN / spike; one device sync each)."""
    seed: int = 0
    """seed of initialisation, batches, augmentation and the VAE noise."""

    def validate(self) -> None:
        for k in ("steps", "batch", "ckpt_every", "keep", "holdout_every", "guard_every"):
            if getattr(self, k) < 1:
                raise ValueError(f"config key 'strand_vae.{k}': must be >= 1, got {getattr(self, k)!r}")
        if not 0.0 <= self.aug_prob <= 1.0:
            raise ValueError(f"config key 'strand_vae.aug_prob': must lie in [0, 1], got {self.aug_prob!r}")
        self.augment.validate()


VAE_PROFILES: dict[str, StrandVAEConfig] = {
    "test": StrandVAEConfig(model=VAEModelConfig(enc_block="basic", enc_layers=(1, 1), enc_widths=(16, 32), dec_layers=3,
                                                 dec_width=32, enc_norm="batch"),
                            steps=60, batch=64, lr=1e-3, lr_min=1e-5, warmup=10, grad_clip=10.0, compile=False,
                            ckpt_every=20, keep=2, holdout_every=3, guard_every=10),
    "preview": StrandVAEConfig(),
    # the paper: ResNet-50 encoder (bottleneck [3, 4, 6, 3]), SIREN 8 x 256, Adam 1e-4 -> 1e-5 cosine
    "paper": StrandVAEConfig(model=VAEModelConfig(enc_block="bottleneck", enc_layers=(3, 4, 6, 3),
                                                  enc_widths=(64, 128, 256, 512), dec_layers=8, dec_width=256,
                                                  enc_norm="batch"),
                             steps=300_000, batch=512, lr=1e-4, lr_min=1e-5, warmup=0, compile=False, ckpt_every=5000,
                             keep=3, holdout_every=20, augment=AugmentConfig(), aug_prob=1.0, guard_every=100),
}


# ------------------------------------------------------------------------ latent textures
@dataclass(frozen=True)
class TextureConfig:
    """The diffusion prior's texture dataset (rule ``hairstyle_textures``): full procedural hairstyles
    encoded by the trained VAE (texel re-rooting needs density, not the VAE's 200 strands)."""

    num_hairstyles: int = 120
    """hairstyles grown (styles and lengths cycle; parting, clumping and noise drawn per hairstyle).
    Preview's 120 against 40: benchmarks/reports/prior_capacity/README.md."""
    num_strands: int = 3000
    """strands per hairstyle."""
    num_augment: int = 2
    """whole-hairstyle augmented copies per hairstyle (1 + num_augment textures each)."""
    seed: int = 0
    """seed of the draws and augmentations; hairstyle seeds start at :data:`TEXTURE_SEED_BASE`."""


#: hairstyle seeds of the texture dataset start here: disjoint from evaluation subjects (< 10,000)
#: and from the VAE's dataset
TEXTURE_SEED_BASE = 5_000_000

TEXTURE_PROFILES: dict[str, TextureConfig] = {
    "test": TextureConfig(num_hairstyles=3, num_strands=1000, num_augment=1),
    "preview": TextureConfig(num_hairstyles=120, num_strands=3000, num_augment=2),
    "paper": TextureConfig(num_hairstyles=343, num_strands=10000, num_augment=4),
}


# ------------------------------------------------------------------------ diffusion prior
@dataclass(frozen=True)
class UNetSizes:
    """Sizes of the denoiser U-Net (``hairlib.prior.unet.UNetConfig`` without the input shape)."""

    model_channels: int = 32
    """channels of the first level."""
    channel_mult: tuple[int, ...] = (1, 2, 2)
    """channel multiplier per level."""
    num_blocks: int = 1
    """residual blocks per encoder level."""
    attn_resolutions: tuple[int, ...] = (8,)
    """resolutions (texels) with self-attention."""
    dropout: float = 0.0
    """dropout of the residual blocks."""


@dataclass(frozen=True)
class DiffusionConfig:
    """Training of the EDM hairstyle prior D on Z_LR (``hairlib.prior.train_diffusion``).

    Optimiser (supplement): AdamW with an inverse-decay schedule
    lr = base (1 + step / inv_gamma)^-power (1 - warmup^(step + 1)) and an EMA of the weights."""

    unet: UNetSizes = field(default_factory=UNetSizes)
    """network sizes."""
    batch_size: int = 16
    """textures per step."""
    steps: int = 2400
    """optimisation steps."""
    ema_decay: float = 0.995
    """EMA decay of the weights."""
    checkpoint_every: int = 400
    """steps between checkpoints."""
    log_every: int = 10
    """steps between curve entries and divergence-guard checks."""
    num_samples: int = 4
    """sampled hairstyles written to ``samples/`` (``.hair`` and a preview PNG each)."""
    realism_samples: int = 48
    """hairstyles sampled for the report's realism figures (the first ``num_samples`` of them are the
    written ones). Few samples make the figures noisy: 16 of them put one prior's curvature ratio outside
    the 25 % target where 48 put it inside (benchmarks/reports/prior_capacity/README.md); 48 cost about
    45 s of sampling at preview."""
    realism_references: int = 0
    """training textures decoded as the realism reference (0: all of them)."""
    sample_steps: int = 18
    """sampler steps (EDM Heun)."""
    eval_textures: int = 8
    """held-out textures of the denoising evaluation."""
    lr: float = 3e-4
    """base learning rate (the paper: 1e-4)."""
    betas: tuple[float, float] = (0.95, 0.999)
    """AdamW betas."""
    eps: float = 1e-6
    """AdamW epsilon."""
    weight_decay: float = 1e-3
    """AdamW weight decay."""
    inv_gamma: float = 20000.0
    """inverse-decay schedule's step scale."""
    power: float = 1.0
    """inverse-decay schedule's power."""
    warmup: float = 0.98
    """exponential warm-up factor in [0, 1) (the paper: 0.99)."""
    latent_scale: Literal["unit", "none"] = "unit"
    """'unit' divides the VAE codes by their on-scalp standard deviation (Latent Diffusion's scale
    factor); 'none' trains on the raw codes."""
    seed: int = 0
    """seed of initialisation, batches, noise and samples."""

    def validate(self) -> None:
        if not 0.0 <= self.warmup < 1.0:
            raise ValueError(f"config key 'diffusion.warmup': must lie in [0, 1), got {self.warmup!r}")
        for k in ("batch_size", "steps", "checkpoint_every", "log_every", "realism_samples"):
            if getattr(self, k) < 1:
                raise ValueError(f"config key 'diffusion.{k}': must be >= 1, got {getattr(self, k)!r}")
        for k in ("num_samples", "realism_references"):
            if getattr(self, k) < 0:
                raise ValueError(f"config key 'diffusion.{k}': must be >= 0, got {getattr(self, k)!r}")


DIFFUSION_PROFILES: dict[str, DiffusionConfig] = {
    "test": DiffusionConfig(unet=UNetSizes(model_channels=16, channel_mult=(1, 2), num_blocks=1, attn_resolutions=(16,)),
                            batch_size=8, steps=60, ema_decay=0.9, checkpoint_every=20, log_every=5, num_samples=2,
                            realism_samples=2, sample_steps=6, eval_textures=2, lr=1e-3, warmup=0.9),
    "preview": DiffusionConfig(),
    # EDM's DDPM++ CIFAR-10 32x32 network with the paper's optimiser
    "paper": DiffusionConfig(unet=UNetSizes(model_channels=128, channel_mult=(1, 2, 2), num_blocks=4,
                                            attn_resolutions=(16,), dropout=0.1),
                             batch_size=64, steps=200_000, ema_decay=0.9999, checkpoint_every=5000, log_every=100,
                             num_samples=16, realism_samples=64, sample_steps=18, eval_textures=32, lr=1e-4, warmup=0.99),
}
