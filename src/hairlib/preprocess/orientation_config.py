"""The orientation stage's profiles (config key ``orientation``): :class:`OrientationConfig` of
:mod:`hairlib.preprocess.orientation` (the Gabor bank and its post-processing, documented there).

The three profiles are equal: the paper's filter bank (``OrientationConfig``'s defaults) at every
size, as the rule ran before this config existed; a smaller bank would change the maps Stage I and
II fit to, not only their cost.
"""

from __future__ import annotations

from hairlib.preprocess.orientation import OrientationConfig

__all__ = ["OrientationConfig", "PROFILES"]

PROFILES: dict[str, OrientationConfig] = {
    "test": OrientationConfig(),
    "preview": OrientationConfig(),
    "paper": OrientationConfig(),
}
