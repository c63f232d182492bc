"""Entry functions of the hair-prior rules: strand_dataset, strand_vae, hairstyle_textures, diffusion_prior."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .common import atomic_file, publish_file, training_run_dir

log = logging.getLogger("hairlib")

#: hairstyles of the diffusion prior's texture dataset, per profile (full hairstyles, unlike the
#: VAE's strand dataset; texel re-rooting needs density, not 10k strands). Seeds start at
#: TEXTURE_SEED_BASE, disjoint from evaluation subjects (< 10,000) and the VAE's dataset.
TEXTURE_PROFILES: dict[str, dict[str, int]] = {
    "test": {"num_hairstyles": 3, "num_strands": 1000, "num_augment": 1},
    "preview": {"num_hairstyles": 40, "num_strands": 3000, "num_augment": 2},
    "paper": {"num_hairstyles": 343, "num_strands": 10000, "num_augment": 4},
}
TEXTURE_SEED_BASE = 5_000_000

def strand_dataset(out_npz: str | Path, *, profile: str, seed: int = 0, usc_dir: str | None = None,
                   usc_scale: float = 1.0) -> Path:
    """Rule ``strand_dataset``: aligned training strands for the strand VAE (procedural
    hairstyles, or USC-HairSalon ``.data`` files when ``usc_dir`` is set)."""
    from ..prior.dataset import build_strand_dataset
    from ..prior.train_vae import vae_profile

    sizes = vae_profile(profile)["dataset"]
    out = Path(out_npz)
    tmp = atomic_file(out)
    build_strand_dataset(tmp, num_hairstyles=int(sizes["num_hairstyles"]),
                         strands_per_hairstyle=int(sizes["strands_per_hairstyle"]), seed=int(seed),
                         usc_dir=usc_dir, usc_scale=float(usc_scale))
    tmp.replace(out)
    return out

def strand_vae(dataset_npz: str | Path, out_pt: str | Path, *, profile: str, device: str = "auto",
               seed: int = 0) -> Path:
    """Rule ``strand_vae``: train E and G; checkpoints, curves and the held-out report go to
    :func:`training_run_dir`, and a killed run resumes from there."""
    from ..prior.train_vae import train_strand_vae

    out_pt = Path(out_pt)
    run = training_run_dir(out_pt, "strand_vae", profile, seed, [dataset_npz])
    path = train_strand_vae(dataset_npz, run, profile=profile, device=device, seed=int(seed), resume=True)
    publish_file(path, out_pt)
    log.info("strand VAE: %s (run folder %s)", out_pt, run)
    return out_pt


def hairstyle_textures(vae_pt: str | Path, out_npz: str | Path, *, profile: str, seed: int = 0) -> Path:
    """Rule ``hairstyle_textures``: latent scalp textures of procedural hairstyles (with
    whole-hairstyle augmentations), encoded by the trained strand VAE."""
    import time

    from ..head.template import template_head
    from ..prior.textures import build_texture_dataset
    from ..prior.vae import load_strand_vae
    from ..synth.hairstyle import HairstyleParams, generate_hairstyle

    if profile not in TEXTURE_PROFILES:
        raise ValueError(f"config key 'profile': unknown profile {profile!r}; choose one of {sorted(TEXTURE_PROFILES)}")
    sizes = TEXTURE_PROFILES[profile]
    rng = np.random.default_rng(TEXTURE_SEED_BASE + int(seed))
    head = template_head()
    styles, lengths, partings = ("straight", "wavy", "curly"), ("short", "medium", "long"), ("none", "center", "left", "right")
    hairstyles = []
    t0 = time.perf_counter()
    for k in range(int(sizes["num_hairstyles"])):
        params = HairstyleParams(style=styles[k % 3], length=lengths[(k // 3) % 3], parting=partings[int(rng.integers(4))],
                                 num_strands=int(sizes["num_strands"]), clumping=float(rng.uniform(0, 0.8)),
                                 noise=float(rng.uniform(0, 0.8)), seed=TEXTURE_SEED_BASE + 1000 * int(seed) + k)
        hairstyles.append(generate_hairstyle(head, params).as_array())
        log.info("hairstyle %d/%d (%s, %s) grown; %.0f s so far", k + 1, sizes["num_hairstyles"], params.style,
                 params.length, time.perf_counter() - t0)
    vae = load_strand_vae(vae_pt, "cpu")
    out = Path(out_npz)
    tmp = atomic_file(out)
    build_texture_dataset(tmp, hairstyles, vae, head, num_augment=int(sizes["num_augment"]), seed=int(seed))
    tmp.replace(out)
    log.info("texture dataset %s: %d hairstyles x %d copies", out, len(hairstyles), 1 + int(sizes["num_augment"]))
    return out


def diffusion_prior(textures_npz: str | Path, vae_pt: str | Path, out_pt: str | Path, *, profile: str,
                    device: str = "auto", seed: int = 0) -> Path:
    """Rule ``diffusion_prior``: train the EDM denoiser on the latent textures (checkpoints,
    curves, samples and the evaluation report beside the output; resumes)."""
    from ..prior.train_diffusion import train_diffusion_prior

    out_pt = Path(out_pt)
    run = training_run_dir(out_pt, "diffusion", profile, seed, [textures_npz, vae_pt])
    path = train_diffusion_prior(textures_npz, vae_pt, run, profile=profile, device=device, seed=int(seed),
                                 resume=True)
    publish_file(path, out_pt)
    log.info("diffusion prior: %s (run folder %s)", out_pt, run)
    return out_pt

