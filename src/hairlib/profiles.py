"""Size profiles: one config key (`profile`) picks the sizes every stage runs at.

* ``test``: seconds per stage, for CI;
* ``preview``: minutes per stage on a 2-core CPU;
* ``paper``: the paper's settings (Sec. 4 and the supplement), meant for a GPU.

Each stage has a frozen config dataclass in its own package and one instance per profile
(:data:`STAGES` says where); config keys override single fields (:func:`stage_config`). The
dataclasses hold every default; ``workflow/schemas/config.schema.yaml`` describes the keys and
their types only (tests/test_stage_configs.py checks that it restates no default).
"""

from __future__ import annotations

from typing import Any, Literal

ProfileName = Literal["test", "preview", "paper"]
PROFILE_NAMES: tuple[str, ...] = ("test", "preview", "paper")


# ---------------------------------------------------------------- typed stage configs
#: Stages with a frozen config dataclass: stage name -> module whose ``PROFILES`` dict maps each
#: profile name to that stage's config instance (see :mod:`hairlib.stage_config`), or
#: "module:NAME" for a module holding several stages' tables.
STAGES: dict[str, str] = {
    "synthetic": "hairlib.synth.config",
    "video": "hairlib.preprocess.config:VIDEO_PROFILES",
    "segnet": "hairlib.preprocess.segnet_config:SEGNET_PROFILES",
    "strand_dataset": "hairlib.prior.config:DATASET_PROFILES",
    "strand_vae": "hairlib.prior.config:VAE_PROFILES",
    "hairstyle_textures": "hairlib.prior.config:TEXTURE_PROFILES",
    "diffusion_prior": "hairlib.prior.config:DIFFUSION_PROFILES",
    "evaluation": "hairlib.metrics.config",
    "fine": "hairlib.fine.config",
    "surface": "hairlib.surface.config",
    "coarse": "hairlib.coarse.config",
    "head": "hairlib.head.config",
    "masks": "hairlib.preprocess.masks_config",
    "landmarks": "hairlib.preprocess.landmarks_config",
    "orientation": "hairlib.preprocess.orientation_config",
}


def stage_config(stage: str, profile: str, overrides: dict[str, Any] | None = None, key: str | None = None):
    """The resolved config of ``stage``: the ``profile``'s instance with ``overrides`` (config keys) applied.

    Raises:
        ValueError: unknown profile or stage, or a bad override (the message names ``key``, by
            default the stage name).
    """
    import importlib

    from .stage_config import override

    if profile not in PROFILE_NAMES:
        raise ValueError(f"config key 'profile': unknown profile {profile!r}; choose one of test, preview, paper")
    if stage not in STAGES:
        raise ValueError(f"no typed config for stage {stage!r}; known stages: {sorted(STAGES)}")
    module, _, name = STAGES[stage].partition(":")
    table = getattr(importlib.import_module(module), name or "PROFILES")
    return override(table[profile], overrides, key or stage)
