"""Entry functions of the hair-prior rules: strand_dataset, strand_vae, hairstyle_textures, diffusion_prior.

Each receives its stage's resolved config (:mod:`hairlib.prior.config`; the workflow passes it as
a plain dict, rebuilt here), writes it as ``config.json`` in its run folder, and the learning
stages take the rule's ``threads`` and the config key ``device`` (a string or a ``torch.device``).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from .common import atomic_file, publish_file, resolve_config, training_run_dir

log = logging.getLogger("hairlib")


def strand_dataset(out_npz: str | Path, config: Any) -> Path:
    """Rule ``strand_dataset``: aligned training strands for the strand VAE (procedural
    hairstyles, or USC-HairSalon ``.data`` files when ``config.usc_dir`` is set).

    Args:
        config: a :class:`hairlib.prior.config.StrandDatasetConfig` or its dict.
    """
    from ..prior.config import StrandDatasetConfig
    from ..prior.dataset import build_strand_dataset
    from ..stage_config import write_config

    cfg = resolve_config(config, StrandDatasetConfig, "prior")
    out = Path(out_npz)
    tmp = atomic_file(out)
    build_strand_dataset(tmp, num_hairstyles=int(cfg.num_hairstyles), strands_per_hairstyle=int(cfg.strands_per_hairstyle),
                         seed=int(cfg.seed), usc_dir=cfg.usc_dir, usc_scale=float(cfg.usc_scale))
    tmp.replace(out)
    write_config(cfg, out.with_name(out.stem + ".config.json"))
    return out


def strand_vae(dataset_npz: str | Path, out_pt: str | Path, config: Any, *, device: Any = "auto",
               threads: int | None = None) -> Path:
    """Rule ``strand_vae``: train E and G; checkpoints, curves, config.json and the held-out report go
    to :func:`training_run_dir` (keyed by the config's hash, the prior's code and the dataset), and a
    killed run resumes from there.

    Args:
        config: a :class:`hairlib.prior.config.StrandVAEConfig` or its dict.
    """
    from ..prior.config import StrandVAEConfig
    from ..prior.train_vae import train_strand_vae

    cfg = resolve_config(config, StrandVAEConfig, "strand_vae")
    out_pt = Path(out_pt)
    run = training_run_dir(out_pt, "strand_vae", cfg, [dataset_npz])
    path = train_strand_vae(dataset_npz, run, config=cfg, device=device, threads=threads, resume=True)
    publish_file(path, out_pt)
    log.info("strand VAE: %s (run folder %s)", out_pt, run)
    return out_pt


def texture_hairstyle_params(cfg) -> list:
    """The :class:`hairlib.synth.hairstyle.HairstyleParams` of rule ``hairstyle_textures``'s hairstyles,
    in order: styles and lengths cycle, parting, clumping and noise are drawn from ``cfg.seed``
    (a :class:`hairlib.prior.config.TextureConfig`)."""
    from ..prior.config import TEXTURE_SEED_BASE
    from ..synth.hairstyle import HairstyleParams

    seed = int(cfg.seed)
    rng = np.random.default_rng(TEXTURE_SEED_BASE + seed)
    styles, lengths, partings = ("straight", "wavy", "curly"), ("short", "medium", "long"), ("none", "center", "left", "right")
    return [HairstyleParams(style=styles[k % 3], length=lengths[(k // 3) % 3], parting=partings[int(rng.integers(4))],
                            num_strands=int(cfg.num_strands), clumping=float(rng.uniform(0, 0.8)),
                            noise=float(rng.uniform(0, 0.8)), seed=TEXTURE_SEED_BASE + 1000 * seed + k)
            for k in range(int(cfg.num_hairstyles))]


def hairstyle_textures(vae_pt: str | Path, out_npz: str | Path, config: Any, *, device: Any = "auto",
                       threads: int | None = None) -> Path:
    """Rule ``hairstyle_textures``: latent scalp textures of procedural hairstyles (with
    whole-hairstyle augmentations), encoded by the trained strand VAE on ``device``.

    Args:
        config: a :class:`hairlib.prior.config.TextureConfig` or its dict.
    """
    import time

    from ..device import configure_torch
    from ..head.template import template_head
    from ..prior.config import TextureConfig
    from ..prior.textures import build_texture_dataset
    from ..prior.vae import load_strand_vae
    from ..stage_config import write_config
    from ..synth.hairstyle import generate_hairstyle

    cfg = resolve_config(config, TextureConfig, "hairstyle_textures")
    dev = configure_torch(device, threads)
    seed = int(cfg.seed)
    head = template_head()
    hairstyles = []
    t0 = time.perf_counter()
    for k, params in enumerate(texture_hairstyle_params(cfg)):
        hairstyles.append(generate_hairstyle(head, params).as_array())
        log.info("hairstyle %d/%d (%s, %s) grown; %.0f s so far", k + 1, cfg.num_hairstyles, params.style,
                 params.length, time.perf_counter() - t0)
    vae = load_strand_vae(vae_pt, dev)
    out = Path(out_npz)
    tmp = atomic_file(out)
    build_texture_dataset(tmp, hairstyles, vae, head, num_augment=int(cfg.num_augment), seed=seed)
    tmp.replace(out)
    write_config(cfg, out.with_name(out.stem + ".config.json"))
    log.info("texture dataset %s: %d hairstyles x %d copies (VAE on %s)", out, len(hairstyles),
             1 + int(cfg.num_augment), dev)
    return out


def diffusion_prior(textures_npz: str | Path, vae_pt: str | Path, out_pt: str | Path, config: Any, *,
                    device: Any = "auto", threads: int | None = None) -> Path:
    """Rule ``diffusion_prior``: train the EDM denoiser on the latent textures (checkpoints,
    curves, samples, config.json and the evaluation report in its run folder; resumes).

    Args:
        config: a :class:`hairlib.prior.config.DiffusionConfig` or its dict.
    """
    from ..prior.config import DiffusionConfig
    from ..prior.train_diffusion import train_diffusion_prior

    cfg = resolve_config(config, DiffusionConfig, "diffusion")
    out_pt = Path(out_pt)
    run = training_run_dir(out_pt, "diffusion", cfg, [textures_npz, vae_pt])
    path = train_diffusion_prior(textures_npz, vae_pt, run, config=cfg, device=device, resume=True,
                                 num_threads=threads)
    publish_file(path, out_pt)
    log.info("diffusion prior: %s (run folder %s)", out_pt, run)
    return out_pt
