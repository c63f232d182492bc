"""Typed configs of the preprocessing stages (head, masks, landmarks, orientation): every profile
resolves, bad config keys fail naming the key, unresolved 'auto' backends are refused, and the
entry functions record the resolved config as ``config.json`` beside their outputs."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from hairlib.io.images import write_image
from hairlib.io.scene import write_scene
from hairlib.io.scene_types import Camera
from hairlib.pipeline.preprocess import landmarks, masks, orientation
from hairlib.profiles import PROFILE_NAMES, stage_config
from hairlib.stage_config import config_dict

STAGES = ("head", "masks", "landmarks", "orientation")


@pytest.mark.parametrize("stage", STAGES)
def test_resolves_under_every_profile(stage):
    for profile in PROFILE_NAMES:
        cfg = stage_config(stage, profile)
        assert config_dict(cfg)["__config__"].endswith("Config"), (stage, profile)


@pytest.mark.parametrize("stage,key,bad_literal", [
    ("head", "head", {"backend": "flame"}),
    ("masks", "subjects[s1].masks", {"backend": "magic"}),
    ("landmarks", "subjects[s1].landmarks", {"backend": "dlib"}),
    ("orientation", "orientation", {"method": "wavelet"}),
])
def test_unknown_key_and_bad_choice_name_the_config_key(stage, key, bad_literal):
    k = re.escape(key)
    with pytest.raises(ValueError, match=rf"'{k}': unknown key.*'nosuch'"):
        stage_config(stage, "test", {"nosuch": 1}, key)
    field = next(iter(bad_literal))
    with pytest.raises(ValueError, match=rf"'{k}\.{field}'"):
        stage_config(stage, "test", bad_literal, key)


def test_nested_and_range_errors():
    cfg = stage_config("masks", "test", {"backend": "portrait", "portrait": {"refine": {"grabcut_iters": 2}}})
    assert cfg.portrait.refine.grabcut_iters == 2 and cfg.portrait.person_source == "pose"
    with pytest.raises(ValueError, match=r"s1\]\.masks\.portrait\.person_source"):
        stage_config("masks", "test", {"portrait": {"person_source": "crowd"}}, "subjects[s1].masks")
    with pytest.raises(ValueError, match=r"masks\.onnx.*unknown key.*'modelpath'"):
        stage_config("masks", "test", {"backend": "onnx", "onnx": {"modelpath": "m.onnx"}})
    with pytest.raises(ValueError, match=r"head\.stage_iters"):
        stage_config("head", "test", {"stage_iters": [60]}, "head")
    with pytest.raises(ValueError, match=r"head\.mesh_fit\.rounds"):
        stage_config("head", "test", {"mesh_fit": {"rounds": "six"}}, "head")
    assert stage_config("head", "test", {"mesh_fit": {"rounds": 2}}).mesh_fit.rounds == 2
    with pytest.raises(ValueError, match=r"landmarks\.min_detection_confidence"):
        stage_config("landmarks", "test", {"min_detection_confidence": 1.5})
    with pytest.raises(ValueError, match="num_angles"):
        stage_config("orientation", "test", {"num_angles": 1})


def test_fit_kwargs_match_fit_head_defaults():
    """The head config's landmark-fit fields are fit_head's keywords, and the profiles keep its defaults."""
    import inspect

    from hairlib.head.fit import fit_head

    params = inspect.signature(fit_head).parameters
    for profile in PROFILE_NAMES:
        for k, v in stage_config("head", profile).fit_kwargs().items():
            assert k in params, k
            assert v == params[k].default, (profile, k, v, params[k].default)


def test_unresolved_auto_and_missing_inputs_are_refused():
    with pytest.raises(ValueError, match=r"masks\.backend.*auto"):
        stage_config("masks", "test").options()
    with pytest.raises(ValueError, match=r"landmarks\.backend.*auto"):
        stage_config("landmarks", "test").options()
    with pytest.raises(ValueError, match=r"landmarks\.path"):
        stage_config("landmarks", "test", {"backend": "provided"}).options()
    with pytest.raises(ValueError, match=r"masks\.onnx"):
        stage_config("masks", "test", {"backend": "onnx"}).options()
    opts = stage_config("landmarks", "test", {"backend": "synthetic", "noise_px": 0.5, "seed": 3}).options()
    assert opts == {"noise_px": 0.5, "seed": 3, "min_visible": 34}


def _scene(root, n=3, h=48, w=64):
    """A scene of n views with a red hair disc over a green person disc, its own hair / bust masks."""
    yy, xx = np.mgrid[0:h, 0:w]
    imgs, hair, bust, cams = [], [], [], []
    for i in range(n):
        hm = (yy - 14 - i) ** 2 + (xx - 32) ** 2 <= 100
        pm = ((yy - 26) ** 2 + (xx - 32) ** 2 <= 324) | hm
        img = np.zeros((h, w, 3), np.uint8)
        img[..., 2] = 200
        img[pm] = (0, 200, 0)
        img[hm] = (200, 0, 0)
        imgs.append(img)
        hair.append(hm.astype(np.float32))
        bust.append((pm & ~hm).astype(np.float32))
        K = np.array([[60.0, 0, (w - 1) / 2], [0, 60.0, (h - 1) / 2], [0, 0, 1]])
        cams.append(Camera(K, np.eye(3), np.array([0.1 * i, 0.0, 1.0]), w, h))
    write_scene(root, images=imgs, cameras=cams, hair_masks=hair, bust_masks=bust)
    return root


def test_entry_functions_write_the_resolved_config(tmp_path):
    scene = _scene(tmp_path / "scene")
    out = masks(scene, tmp_path / "masks", {"backend": "provided", "min_views": 3})
    rec = json.loads((out / "config.json").read_text())
    assert rec["__config__"] == "MasksConfig" and rec["backend"] == "provided" and rec["min_views"] == 3
    assert json.loads((out / "masks.json").read_text())["views"] == ["000", "001", "002"]
    with pytest.raises(ValueError, match=r"masks\.backend.*auto"):
        masks(scene, tmp_path / "masks_auto", {"backend": "auto"})
    assert not (tmp_path / "masks_auto").exists()

    cfg = config_dict(stage_config("orientation", "test", {"num_angles": 36}))
    o = orientation(scene, tmp_path / "orientation", cfg, masks_dir=out, threads=1)
    rec = json.loads((o / "config.json").read_text())
    assert rec["__config__"] == "OrientationConfig" and rec["num_angles"] == 36
    assert sorted(p.name for p in o.glob("*.npz")) == ["000.npz", "001.npz", "002.npz"]

    provided = tmp_path / "lmk_in"
    provided.mkdir()
    pts = np.stack([np.linspace(10, 50, 68), np.linspace(5, 40, 68)], 1)
    for i in range(3):
        np.save(provided / f"{i:03d}.npy", pts + i)
    lm = landmarks(scene, tmp_path / "landmarks", {"backend": "provided", "path": str(provided)})
    rec = json.loads((lm / "config.json").read_text())
    assert rec["__config__"] == "LandmarksConfig" and rec["path"] == str(provided)
    assert json.loads((lm / "001.json").read_text())["has_face"] is True
