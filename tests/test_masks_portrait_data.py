"""Segnet training-data augmentation added for real photos (issue #15): illumination field,
shot + chroma noise, motion blur; photometric only, so labels never change."""

from __future__ import annotations

import numpy as np

from hairlib.preprocess.seg_data import SynthConfig, _light_field, _motion_kernel, synthesize_view


def _render():
    s = 96
    rgb = np.full((s, s, 3), 128, np.uint8)
    hair, bust = np.zeros((s, s), np.uint8), np.zeros((s, s), np.uint8)
    hair[14:44, 24:72] = 255
    bust[44:96, 30:66] = 255
    rgb[hair > 0], rgb[bust > 0] = (80, 50, 30), (200, 160, 130)
    return rgb, hair, bust


def test_light_field_is_smooth_and_bounded():
    for seed in range(20):
        g = _light_field(np.random.default_rng(seed), 64, 0.35)
        assert g.shape == (64, 64) and g.min() > 0.35 and g.max() < 1.65
        assert np.abs(np.diff(g, axis=1)).max() < 0.05  # smooth: a field, not noise


def test_motion_kernel_is_a_normalised_line():
    for seed in range(20):
        k = _motion_kernel(np.random.default_rng(seed), 128)
        assert k.ndim == 2 and k.shape[0] == k.shape[1] and k.shape[0] % 2 == 1
        assert abs(float(k.sum()) - 1.0) < 1e-5 and (k > 0).sum() >= 2


def test_new_photometric_steps_change_pixels_but_never_labels():
    rgb, hair, bust = _render()
    off = SynthConfig(p_light=0.0, p_shot_noise=0.0, p_motion_blur=0.0, p_noise=1.0)
    on = SynthConfig(p_light=1.0, p_shot_noise=1.0, p_motion_blur=1.0, p_noise=1.0)
    changed = 0
    for seed in range(6):
        x0, l0 = synthesize_view(rgb, hair, bust, np.random.default_rng(seed), 64, off)
        x1, l1 = synthesize_view(rgb, hair, bust, np.random.default_rng(seed), 64, on)
        np.testing.assert_array_equal(l0, l1)
        assert x1.dtype == np.uint8 and x1.shape == (64, 64, 3)
        changed += int(np.abs(x0.astype(int) - x1.astype(int)).mean() > 1.0)
    assert changed >= 5
