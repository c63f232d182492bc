"""Rule fine's entry function end to end on a tiny oracle subject: every output of the contract, the
strands rooted on the scalp and never deeper than the trim depth inside the bust, the baselines, and
the full method (render + prior terms) running a few steps."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from hairlib.fine.config import PROFILES


@pytest.fixture(scope="module")
def subject(tmp_path_factory):
    from _fine_subject import tiny_diffusion, tiny_vae, write_tiny_subject

    from hairlib.coarse.oracle import OracleConfig, build_oracle, write_visible_surface

    root = write_tiny_subject(tmp_path_factory.mktemp("fine") / "s", num_strands=200)
    build_oracle(root / "scene", root / "head", root / "coarse",
                 OracleConfig(resolution=32, point_spacing=0.002, bust_samples=30_000))
    write_visible_surface(root / "scene", root / "coarse", root / "head", root / "surface", num_points=400)
    tiny_vae(root / "vae.pt")
    tiny_diffusion(root / "diffusion.pt")
    return root


def _run(subject, method: str, folder: str = "fine", **kw):
    from hairlib.pipeline.fine import fine

    torch.set_num_threads(1)
    kw = {"export_strands": 300, **kw}
    cfg = dataclasses.replace(PROFILES["test"], iterations=3, checkpoint_every=2, log_every=1, num_roots=1000,
                              strands_per_iter=50, render_strands=50, render_resolution=96,
                              strand_width=0.004, **kw)  # wide ribbons on 5 mm pixels: some cover a pixel
    out = subject / folder / method
    fine(subject / "scene", subject / "coarse", subject / "surface", subject / "head", subject / "vae.pt",
         subject / "diffusion.pt", out, method=method, cfg=cfg, device="cpu", masks_dir=subject / "masks")
    return out


@pytest.mark.parametrize("method", ["geom", "field_trace", "prior_sample", "fine"])
def test_fine_outputs(subject, method) -> None:
    from hairlib.io.strands import read_strands

    out = _run(subject, method)
    for name in ("strands.hair", "strands.ply", "strands.usdc", "config.json", "metrics.json", "curves.csv"):
        assert (out / name).is_file(), name
    assert (out / "renders" / "strands_on_views.png").is_file() and (out / "checkpoints").is_dir()
    m = json.loads((out / "metrics.json").read_text())
    assert m["method"] == method and m["strands"]["num_strands"] > 0
    assert m["strands"]["max_depth_inside_bust_m"] <= 0.002 + 2e-4  # trimmed (trilinear grid)
    ss = read_strands(out / "strands.hair")
    assert ss.num_strands == m["strands"]["num_strands"]
    assert m["strands"]["max_length_m"] <= m["strands"]["export_max_length_m"] + 1e-6  # cut at l_max
    if method != "field_trace":
        assert m["strands"]["max_root_distance_to_scalp_m"] < 0.003  # rooted on the scalp texels
    cfg = json.loads((out / "config.json").read_text())
    if method == "geom":
        assert cfg["losses"]["prior"] is False and cfg["losses"]["rgb"] is False
        assert (out / "checkpoints" / "ckpt_step3.pt").is_file()
    if method == "fine":
        assert set(m["training"]["final"]) == {"vol", "chm", "orient", "silhouette", "rgb", "prior", "length"}


def test_render_loss_gradients_reach_the_texture(subject) -> None:
    from hairlib.coarse.grids import load_grid
    from hairlib.fine.config import method_config
    from hairlib.fine.decode import load_fitted_head
    from hairlib.fine.trainer import FineModel, compute_losses
    from hairlib.io.scene import load_scene
    from hairlib.pipeline.fine import build_inputs
    from hairlib.prior.vae import load_strand_vae

    cfg = dataclasses.replace(method_config(PROFILES["test"], "mask"), num_roots=1000, strands_per_iter=200,
                              render_strands=200, render_resolution=32, strand_width=0.004)
    scene = load_scene(subject / "scene")
    head, verts = load_fitted_head(subject / "head")
    inputs, dec = build_inputs(scene, subject / "coarse", subject / "surface", subject / "masks", head, verts,
                               load_grid(subject / "coarse" / "hair_sdf.npz"), load_strand_vae(subject / "vae.pt"),
                               cfg, 1.0, 0.2, "cpu")
    model = FineModel(cfg, inputs.render_modules)
    terms, _ = compute_losses(0, model, dec, inputs, cfg, None, torch.Generator().manual_seed(0))
    assert 0 < float(terms["silhouette"]) <= 1
    terms["silhouette"].backward()
    g = sum(float(p.grad.abs().sum()) for p in model.texture.parameters() if p.grad is not None)
    assert np.isfinite(g) and g > 0


def test_unknown_method_and_missing_surface(subject, tmp_path) -> None:
    from hairlib.pipeline.fine import fine, load_surface_points

    with pytest.raises(ValueError, match="unknown"):
        fine(subject / "scene", subject / "coarse", subject / "surface", subject / "head", subject / "vae.pt",
             None, tmp_path / "x", method="nope", cfg=PROFILES["test"], device="cpu")
    with pytest.raises(ValueError, match="points.npz"):
        load_surface_points(tmp_path)


def test_export_only_change_reexports_without_training(subject) -> None:
    """Exact reruns: a change to an export-only field (hairlib.fine.config.EXPORT_ONLY_FIELDS) reuses the
    finished training run (no step taken) and exports anew; a training field starts a new run."""
    def training(out):
        return json.loads((out / "metrics.json").read_text())["training"]

    out = _run(subject, "geom", folder="rerun")
    assert training(out)["resumed_from"] == 0 and training(out)["steps"] == 3
    out = _run(subject, "geom", folder="rerun", export_strands=120, length_trim=False)
    t = training(out)
    assert t["resumed_from"] == 3 and t["steps"] == 3  # the finished run, not retrained
    m = json.loads((out / "metrics.json").read_text())["strands"]
    assert m["num_strands"] == 120 and "export_max_length_m" not in m  # exported with the new fields
    assert len(list((subject / "rerun" / "runs").glob("geom-*"))) == 1
    out = _run(subject, "geom", folder="rerun", lr=1e-4)
    assert training(out)["resumed_from"] == 0
    assert len(list((subject / "rerun" / "runs").glob("geom-*"))) == 2


def test_run_key_counts_training_inputs_not_export(subject, monkeypatch) -> None:
    import hairlib.provenance
    from hairlib.pipeline.fine import _run_key

    cfg = PROFILES["test"]
    files = [subject / "vae.pt", subject / "coarse" / "hair_sdf.npz", subject / "masks" / "hair"]
    key = _run_key(cfg, "geom", files)
    assert _run_key(dataclasses.replace(cfg, export_strands=7, bust_trim_depth=0.01, length_trim=False), "geom",
                    files) == key
    assert _run_key(dataclasses.replace(cfg, lr=cfg.lr * 2), "geom", files) != key
    assert _run_key(cfg, "fine", files) != key
    assert _run_key(cfg, "geom", files[:2]) != key  # the masks folder's contents count
    monkeypatch.setattr(hairlib.provenance, "entry_hash", lambda entry: "other code")
    assert _run_key(cfg, "geom", files) != key  # the training code counts
