"""Hair priors: strand VAE and hairstyle diffusion prior (issue #5)."""

from __future__ import annotations

from pathlib import Path


def train_strand_vae(dataset: Path, out: Path, profile: str, device: str) -> None:
    raise NotImplementedError("the strand VAE is issue #5 (not built yet)")


def train_diffusion_prior(textures: Path, vae: Path, out: Path, profile: str, device: str) -> None:
    raise NotImplementedError("the hairstyle diffusion prior is issue #5 (not built yet)")
