"""Hair priors (issue #5): strand dataset and TBN alignment (``dataset``, ``alignment``,
``augment``), strand VAE (``vae``, ``train_vae``), latent scalp textures (``textures``), EDM
diffusion prior (``unet``, ``edm``, ``sampler``, ``train_diffusion``), shared training utilities
(``training``), the stages' typed configs (``config``). The workflow's entry points are in
:mod:`hairlib.pipeline`.

``train_strand_vae`` and ``train_diffusion_prior`` load on first use (PEP 562), so reading
``hairlib.prior.config`` when the workflow is parsed does not import torch.
"""

from __future__ import annotations

import importlib

_NAMES = {"train_strand_vae": "train_vae", "train_diffusion_prior": "train_diffusion"}
__all__ = sorted(_NAMES)


def __getattr__(name: str):
    if name in _NAMES:
        return getattr(importlib.import_module(f"{__name__}.{_NAMES[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
