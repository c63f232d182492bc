"""Hair priors (issue #5): strand dataset and TBN alignment (``dataset``, ``alignment``,
``augment``), strand VAE (``vae``, ``train_vae``), latent scalp textures (``textures``), EDM
diffusion prior (``unet``, ``edm``, ``sampler``, ``train_diffusion``), shared training utilities
(``training``). The workflow's entry points are in :mod:`hairlib.pipeline`."""

from __future__ import annotations

from .train_diffusion import train_diffusion_prior
from .train_vae import train_strand_vae

__all__ = ["train_strand_vae", "train_diffusion_prior"]
