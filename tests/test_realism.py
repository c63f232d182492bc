"""The diffusion prior's realism measure (hairlib.prior.realism): known answers on a sphere "bust"."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from hairlib.io.strandset import StrandSet
from hairlib.prior.realism import realism_stats, realism_verdict
from hairlib.synth.collision import BustCollider

R = 0.1  # sphere radius, metres


@pytest.fixture(scope="module")
def sphere():
    m = trimesh.creation.icosphere(subdivisions=4, radius=R)
    head = SimpleNamespace(meta={"head_center": np.zeros(3)}, v_template=np.asarray(m.vertices))
    return head, BustCollider(np.asarray(m.vertices), np.asarray(m.faces))


def _radial(dirs: np.ndarray, start: float, stop: float, n: int = 11) -> np.ndarray:
    """(N, n, 3) straight strands along unit ``dirs`` from radius ``start`` to ``stop``."""
    t = np.linspace(start, stop, n)
    return (dirs[:, None, :] * t[None, :, None]).astype(np.float32)


def test_outward_strands_score_no_penetration_and_known_length(sphere):
    head, col = sphere
    d = np.array([[0, 1, 0], [1, 0, 0], [0, 0, 1.0]])
    st = realism_stats([StrandSet.from_array(_radial(d, R, R + 0.05))], head, col)
    assert st["inside_share"] == 0.0 and st["deep_share"] == 0.0
    assert st["length_mean_m"] == pytest.approx(0.05, rel=1e-5)
    assert st["curvature_mean"] == pytest.approx(0.0, abs=1e-6)
    assert st["dir_out_mean"] == pytest.approx(1.0, abs=1e-6)


def test_roots_on_the_surface_do_not_count_and_inward_points_do(sphere):
    head, col = sphere
    d = np.array([[0, 1, 0], [1, 0, 0.0]])
    # roots on the surface; one strand goes out, one goes 5 cm straight in
    out = _radial(d[:1], R, R + 0.05)
    inn = _radial(d[1:], R, R - 0.05)
    st = realism_stats([StrandSet.from_array(np.concatenate([out, inn]))], head, col)
    assert st["inside_share"] == pytest.approx(0.5)  # 10 of 20 non-root points
    # the inward points lie 5, 10, ..., 50 mm deep: every one of them deeper than 2 mm
    assert st["deep_share"] == pytest.approx(0.5)
    assert st["dir_out_mean"] == pytest.approx(0.0, abs=1e-6)


def test_verdict_ratios_and_targets():
    ref = {"length_mean_m": 0.2, "curvature_mean": 0.1, "inside_share": 0.005}
    ok = realism_verdict({"length_mean_m": 0.24, "curvature_mean": 0.08, "inside_share": 0.009}, ref)
    assert ok["meets"] and ok["length_ratio"] == pytest.approx(1.2) and ok["curvature_ratio"] == pytest.approx(0.8)
    bad = realism_verdict({"length_mean_m": 0.26, "curvature_mean": 0.1, "inside_share": 0.001}, ref)
    assert not bad["meets"] and not bad["length_ok"] and bad["curvature_ok"] and bad["inside_ok"]
    assert not realism_verdict({"length_mean_m": 0.2, "curvature_mean": 0.1, "inside_share": 0.01}, ref)["inside_ok"]


def test_empty_list_raises(sphere):
    head, col = sphere
    with pytest.raises(ValueError, match="no hairstyles"):
        realism_stats([], head, col)
