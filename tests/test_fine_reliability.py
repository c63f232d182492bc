"""Stage II's w_orient follows Stage I's orientation reliability (hairlib.fine.reliability, issue #16):
known answers from hand-made training curves, and the rule's entry applying it."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from hairlib.fine.config import PROFILES
from hairlib.fine.reliability import CHANCE_DIR, orientation_reliability, scaled_orient_weight
from hairlib.pipeline.fine import orient_weight


def _curve(values, start_step=0, every=10):
    return [{"step": start_step + i * every, "dir": v} for i, v in enumerate(values)]


def test_chance_level_is_the_mean_angle_of_random_undirected_directions():
    import numpy as np

    rng = np.random.default_rng(0)
    d = np.abs(rng.uniform(0, np.pi, 200_000) - rng.uniform(0, np.pi, 200_000))
    assert np.minimum(d, np.pi - d).mean() == pytest.approx(CHANCE_DIR, abs=2e-3)


def test_reliability_from_the_tail_of_the_curve():
    # L_dir off (0) for the first steps, high early, 0.5 rad over the last fifth
    curve = [{"step": s, "dir": 0.0} for s in range(0, 100, 10)] + _curve([0.7] * 40 + [0.5] * 10, start_step=100)
    rho, read = orientation_reliability({"curve": curve})
    assert read["entries"] == 10 and read["mean_dir_rad"] == pytest.approx(0.5)
    assert rho == pytest.approx(1 - 0.5 / (math.pi / 4))
    rho_all, _ = orientation_reliability({"curve": curve}, tail=1.0)
    assert rho_all == pytest.approx(1 - (0.7 * 40 + 0.5 * 10) / 50 / (math.pi / 4))


def test_reliability_is_clipped_and_none_without_a_curve():
    assert orientation_reliability({"curve": _curve([1.2] * 5)})[0] == 0.0  # worse than chance
    assert orientation_reliability({"curve": _curve([0.0] * 5)})[0] is None  # L_dir never on
    assert orientation_reliability({"backend": "oracle"})[0] is None
    with pytest.raises(ValueError, match="tail"):
        orientation_reliability({"curve": _curve([0.5])}, tail=0.0)


def test_scaled_weight():
    assert scaled_orient_weight(0.1, 0.45, 0.3) == pytest.approx(0.1)
    assert scaled_orient_weight(0.1, 0.15, 0.3) == pytest.approx(0.05)
    assert scaled_orient_weight(0.1, 0.0, 0.3) == 0.0
    with pytest.raises(ValueError, match="orient_rho_full"):
        scaled_orient_weight(0.1, 0.2, 0.0)


def _coarse(tmp_path, metrics):
    d = tmp_path / "coarse"
    d.mkdir()
    (d / "metrics.json").write_text(json.dumps(metrics))
    return d


def test_rule_entry_scales_w_orient_and_records_it(tmp_path):
    assert PROFILES["preview"].losses.orient_scale == "fixed" and PROFILES["paper"].losses.orient_scale == "fixed"
    cfg = dataclasses.replace(PROFILES["preview"], losses=dataclasses.replace(PROFILES["preview"].losses,
                                                                              orient_scale="reliability"))
    curly = _coarse(tmp_path, {"backend": "grid", "curve": _curve([0.75] * 20)})
    out, info = orient_weight(cfg, "fine", curly)
    rho = 1 - 0.75 / CHANCE_DIR
    assert info["rho"] == pytest.approx(rho)
    assert out.losses.w_orient == pytest.approx(cfg.losses.w_orient * rho / cfg.losses.orient_rho_full)
    assert out.losses.orient_scale == "fixed"  # the written config reproduces the run as is
    assert info["w_orient"] == out.losses.w_orient and info["w_orient_config"] == cfg.losses.w_orient
    # the paper profile, a baseline and a fit without L_orient are left alone
    for c, m in ((PROFILES["paper"], "fine"), (cfg, "prior_sample"),
                 (dataclasses.replace(cfg, losses=dataclasses.replace(cfg.losses, orient=False)), "fine")):
        assert orient_weight(c, m, curly)[0] == c
    # the oracle's beta is the truth: no curve, weight kept
    oracle = tmp_path / "o"
    oracle.mkdir()
    (oracle / "metrics.json").write_text(json.dumps({"backend": "oracle"}))
    assert orient_weight(cfg, "fine", oracle)[0] == cfg


def test_missing_or_broken_metrics_name_the_file(tmp_path):
    cfg = dataclasses.replace(PROFILES["preview"], losses=dataclasses.replace(PROFILES["preview"].losses,
                                                                              orient_scale="reliability"))
    with pytest.raises(FileNotFoundError, match="metrics.json"):
        orient_weight(cfg, "fine", tmp_path)
    (tmp_path / "metrics.json").write_text("{not json")
    with pytest.raises(ValueError, match="metrics.json"):
        orient_weight(cfg, "fine", tmp_path)


def test_config_key_errors():
    from hairlib.profiles import stage_config

    with pytest.raises(ValueError, match="orient_scale"):
        stage_config("fine", "preview", {"losses": {"orient_scale": "sometimes"}}).validate()
    with pytest.raises(ValueError, match="orient_rho_full"):
        stage_config("fine", "preview", {"losses": {"orient_rho_full": 0.0}}).validate()
