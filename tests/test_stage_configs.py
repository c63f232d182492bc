"""Typed stage configs: every registered stage resolves under every profile, config keys override
fields (and bad ones fail naming the key), the schema restates no default the dataclasses hold,
and the shipped profile values are the ones the trained models were made with."""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path

import pytest
import yaml

from hairlib.profiles import PROFILE_NAMES, STAGES, stage_config
from hairlib.stage_config import config_dict, read_config, write_config

ROOT = Path(__file__).resolve().parent.parent
SCHEMA = yaml.safe_load((ROOT / "workflow" / "schemas" / "config.schema.yaml").read_text())
SUBJECT = SCHEMA["properties"]["subjects"]["items"]["properties"]

#: schema block -> (stage, {schema key: dataclass field}) for the keys that are config fields
BLOCKS = {
    "synthetic": (SUBJECT["synthetic"], "synthetic", {"rig": "layout"}),
    "video": (SUBJECT["video"], "video", {}),
    "prior": (SCHEMA["properties"]["prior"], "strand_dataset", {}),
    "evaluation": (SCHEMA["properties"]["evaluation"], "evaluation", {}),
    "masks": (SUBJECT["masks"], "masks", {}),
    "landmarks": (SUBJECT["landmarks"], "landmarks", {}),
    "head": (SCHEMA["properties"]["head"], "head", {}),
    "orientation": (SCHEMA["properties"]["orientation"], "orientation", {}),
}
NOT_FIELDS = {"fine_methods"}  # the workflow's own list of Stage II methods to evaluate


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_every_stage_resolves_under_every_profile(stage, tmp_path):
    for profile in PROFILE_NAMES:
        cfg = stage_config(stage, profile)
        assert dataclasses.is_dataclass(cfg) and type(cfg).__dataclass_params__.frozen, (stage, profile)
        path = write_config(cfg, tmp_path / f"{stage}_{profile}.json")
        assert config_dict(read_config(type(cfg), path)) == config_dict(cfg)


@pytest.mark.parametrize("name", sorted(BLOCKS))
def test_schema_describes_fields_without_restating_defaults(name):
    block, stage, rename = BLOCKS[name]
    fields = {f.name: f for f in dataclasses.fields(stage_config(stage, "preview"))}
    hints = typing.get_type_hints(type(stage_config(stage, "preview")))
    for key, prop in block["properties"].items():
        if key in NOT_FIELDS:
            continue
        field = rename.get(key, key)
        assert field in fields, f"schema key {name}.{key} is no field of the {stage} config"
        assert "default" not in prop, f"schema key {name}.{key} restates a default of the {stage} config"
        assert prop.get("description"), f"schema key {name}.{key} has no description"
        if "enum" in prop and typing.get_origin(hints[field]) is typing.Literal:
            assert set(prop["enum"]) == set(typing.get_args(hints[field])), f"{name}.{key}: schema enum != Literal"


def test_baseline_names_in_one_place():
    from hairlib.metrics.config import BASELINES

    enum = SCHEMA["properties"]["evaluation"]["properties"]["baselines"]["items"]["enum"]
    assert tuple(enum) == BASELINES == stage_config("evaluation", "preview").baselines


def test_overrides_and_errors_name_the_key():
    cfg = stage_config("synthetic", "test", {"style": "curly", "num_views": 4}, "subjects[s1].synthetic")
    assert (cfg.style, cfg.num_views, cfg.width) == ("curly", 4, 96)
    with pytest.raises(ValueError, match=r"subjects\[s1\]\.synthetic\.style"):
        stage_config("synthetic", "test", {"style": "frizzy"}, "subjects[s1].synthetic")
    with pytest.raises(ValueError, match="unknown key"):
        stage_config("strand_vae", "test", {"stepz": 3})
    with pytest.raises(ValueError, match="latent_scale"):
        stage_config("diffusion_prior", "test", {"latent_scale": "per-channel"})
    nested = stage_config("diffusion_prior", "test", {"unet": {"model_channels": 8}})
    assert nested.unet.model_channels == 8 and nested.unet.channel_mult == (1, 2)
    with pytest.raises(ValueError, match="profile"):
        stage_config("evaluation", "huge")


def test_profile_values_of_the_trained_models():
    """The values the shipped models were trained with (the old dict tables): a change here changes
    the trained prior and the figures of benchmarks/reports/."""
    vae = stage_config("strand_vae", "preview")
    assert (vae.steps, vae.batch, vae.lr, vae.warmup, vae.compile, vae.holdout_every) == (18000, 64, 2e-3, 500, True, 20)
    assert (vae.model.enc_layers, vae.model.enc_widths, vae.model.dec_layers, vae.model.dec_width,
            vae.model.enc_norm) == ((1, 1, 1), (16, 32, 64), 4, 64, "none")
    assert stage_config("strand_vae", "test").model.enc_norm == "batch"  # vae.DEFAULT_MODEL's, as before
    ds = stage_config("strand_dataset", "preview")
    assert (ds.num_hairstyles, ds.strands_per_hairstyle) == (343, 200)
    d = stage_config("diffusion_prior", "preview")
    assert (d.steps, d.batch_size, d.lr, d.warmup, d.ema_decay, d.unet.model_channels) == (2400, 16, 3e-4, 0.98, 0.995, 32)
    p = stage_config("diffusion_prior", "paper")
    assert (p.lr, p.warmup, p.betas, p.weight_decay, p.unet.num_blocks) == (1e-4, 0.99, (0.95, 0.999), 1e-3, 4)
    t = stage_config("hairstyle_textures", "preview")
    assert (t.num_hairstyles, t.num_strands, t.num_augment) == (120, 3000, 2)
    s = stage_config("segnet", "preview")
    assert (s.steps, s.input_size, s.channels, s.data.num_subjects, s.held_out_subjects) == (2000, 96, (16, 32, 48, 64), 30, 4)
    e = stage_config("evaluation", "test")
    assert (e.max_strands, e.num_points, e.thresholds) == (1000, 100, ((2.0, 20.0), (3.0, 30.0), (4.0, 40.0)))
    syn = stage_config("synthetic", "paper")
    assert (syn.num_strands, syn.num_views, syn.width, syn.spp) == (50000, 70, 2048, 64)
    assert stage_config("video", "test").num_frames == 16
