"""Size profiles: one config key (`profile`) picks the sizes every stage runs at.

* ``test``: seconds per stage, for CI;
* ``preview``: minutes per stage on a 2-core CPU;
* ``paper``: the paper's settings (Sec. 4 and the supplement), meant for a GPU.

Only sizes live here (views, resolution, strands, iterations); every other setting is a
config key whose single default lives in ``workflow/schemas/config.schema.yaml``.
Stages that do not exist yet get their rows when their issue lands.
"""

from __future__ import annotations

import copy
from typing import Any, Literal

ProfileName = Literal["test", "preview", "paper"]

PROFILES: dict[str, dict[str, dict[str, Any]]] = {
    "test": {
        "synthetic": {"num_strands": 1000, "num_views": 8, "width": 96, "height": 96, "spp": 4},
        "evaluation": {"max_strands": 1000},
        "video": {"num_frames": 16},
    },
    "preview": {
        "synthetic": {"num_strands": 10000, "num_views": 16, "width": 256, "height": 256, "spp": 16},
        "evaluation": {"max_strands": 10000},
        "video": {"num_frames": 60},
    },
    # The paper renders its synthetic scenes (Cem Yuksel's models, 50k strands after
    # resampling) as 70 views of 2048 x 2048 px (supplement, "Cem Yuksel's Hair Models"),
    # and evaluates with 50,000 strands a side ("Evaluation protocol").
    "paper": {
        "synthetic": {"num_strands": 50000, "num_views": 70, "width": 2048, "height": 2048, "spp": 64},
        "evaluation": {"max_strands": 50000},
        # supplement, "Monocular videos": 60 frames equally spaced around the subject
        "video": {"num_frames": 60},
    },
}


def profile_settings(profile: str, stage: str) -> dict[str, Any]:
    """The sizes of ``stage`` under ``profile`` (a copy, safe to update)."""
    if profile not in PROFILES:
        raise ValueError(f"config key 'profile': unknown profile {profile!r}; choose one of {sorted(PROFILES)}")
    table = PROFILES[profile]
    if stage not in table:
        raise ValueError(f"profile {profile!r} has no sizes for stage {stage!r}; known stages: {sorted(table)}")
    return copy.deepcopy(table[stage])


def resolve(profile: str, stage: str, overrides: dict[str, Any] | None) -> dict[str, Any]:
    """Profile sizes of ``stage`` updated with the non-None ``overrides`` from the config."""
    out = profile_settings(profile, stage)
    out.update({k: v for k, v in (overrides or {}).items() if v is not None})
    return out


# ---------------------------------------------------------------- typed stage configs
#: Stages with a frozen config dataclass: stage name -> module whose ``PROFILES`` dict maps each
#: profile name to that stage's config instance (see :mod:`hairlib.stage_config`).
STAGES: dict[str, str] = {
    "fine": "hairlib.fine.config",
    "surface": "hairlib.surface.config",
}


def stage_config(stage: str, profile: str, overrides: dict[str, Any] | None = None, key: str | None = None):
    """The resolved config of ``stage``: the ``profile``'s instance with ``overrides`` (config keys) applied.

    Raises:
        ValueError: unknown profile or stage, or a bad override (the message names ``key``, by
            default the stage name).
    """
    import importlib

    from .stage_config import override

    if profile not in ("test", "preview", "paper"):
        raise ValueError(f"config key 'profile': unknown profile {profile!r}; choose one of test, preview, paper")
    if stage not in STAGES:
        raise ValueError(f"no typed config for stage {stage!r}; known stages: {sorted(STAGES)}")
    table = importlib.import_module(STAGES[stage]).PROFILES
    return override(table[profile], overrides, key or stage)
