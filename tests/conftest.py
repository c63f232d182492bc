"""Shared fixtures: tiny synthetic data built in the tests themselves."""

from __future__ import annotations

import os

import numpy as np
import pytest

# Two cores in CI: keep BLAS from oversubscribing when pytest runs heavier tests.
os.environ.setdefault("OMP_NUM_THREADS", "2")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@pytest.fixture
def toy_strands():
    """Three strands of different lengths hanging from a 10 cm sphere (metres)."""
    from hairlib.io.strandset import StrandSet

    strands = []
    for i, n in enumerate((5, 12, 30)):
        t = np.linspace(0, 1, n)[:, None]
        root = np.array([0.02 * i, 0.1, 0.0])
        strands.append(root + t * np.array([0.0, -0.1 - 0.05 * i, 0.02]))
    return StrandSet.from_list([s.astype(np.float32) for s in strands])
