"""Profiles of rule ``synthetic_subject``: the sizes of a generated subject per profile.

The config class is :class:`hairlib.synth.subject.SyntheticSubjectConfig` (its defaults are the
``preview`` sizes); the schema's ``subjects[].synthetic`` block only describes the keys.
"""

from __future__ import annotations

from hairlib.synth.subject import SyntheticSubjectConfig

PROFILES: dict[str, SyntheticSubjectConfig] = {
    "test": SyntheticSubjectConfig(num_strands=1000, num_views=8, width=96, height=96, spp=4),
    "preview": SyntheticSubjectConfig(num_strands=10000, num_views=16, width=256, height=256, spp=16),
    # The paper renders its synthetic scenes (Cem Yuksel's models, 50k strands after resampling)
    # as 70 views of 2048 x 2048 px (supplement, "Cem Yuksel's Hair Models").
    "paper": SyntheticSubjectConfig(num_strands=50000, num_views=70, width=2048, height=2048, spp=64),
}
