"""Refined masks (issue #15): Stage I writes the hair / bust / person masks its meshes render in every
view (coarse/masks_refined/), and Stage II's render loss reads them with mask_source 'refined'.
Known answers from the analytic two-sphere subject of tests/_coarse_scene.py (exact masks)."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

import _coarse_scene as cs
from hairlib.coarse.config import PROFILES
from hairlib.io.images import read_mask, write_mask

torch.set_num_threads(1)
N_VIEWS, SIZE = 8, 32
FAST = replace(PROFILES["test"], images_per_batch=2, rays_per_image=32, iterations=200, checkpoint_every=100,
               log_every=50, grid_upsample_at=(0.5,), dir_start=0.25, bound_scale=1.0)


def _truth(n_views=N_VIEWS, size=SIZE) -> list[tuple[np.ndarray, np.ndarray]]:
    """Exact (hair, bust) bool masks of the ring views."""
    return [(h > 0.5, b > 0.5) for _, h, b, _ in (cs.render(c, size) for c in cs.ring_cameras(n_views, size))]


def _iou(a, b) -> float:
    return float((a & b).sum() / (a | b).sum())


def _sphere_meshes():
    hair = trimesh.creation.icosphere(subdivisions=4, radius=cs.HAIR_R)
    bust = trimesh.creation.icosphere(subdivisions=4, radius=cs.HEAD_R)
    hair.apply_translation(cs.HAIR_C)
    bust.apply_translation(cs.HEAD_C)
    return hair, bust


@pytest.fixture(scope="module")
def subject(tmp_path_factory):
    """The analytic subject with ground truth in its scene (scene/masks = the exact masks, gt/bust.obj =
    the head sphere) and corrupted input masks: view 003 lost the lower half of its hair (to bust)."""
    root = cs.write_subject(tmp_path_factory.mktemp("refined") / "subj", n_views=N_VIEWS, size=SIZE)
    shutil.copytree(root / "masks", root / "scene" / "masks")
    (root / "scene" / "gt").mkdir()
    shutil.copy(root / "head" / "head.obj", root / "scene" / "gt" / "bust.obj")
    h = read_mask(root / "masks" / "hair" / "003.png") > 0.5
    rows = np.flatnonzero(h.any(1))
    lost = h.copy()
    lost[: (rows[0] + rows[-1]) // 2 + 1] = False  # keep the lower half only: the upper half is lost
    person = read_mask(root / "masks" / "person" / "003.png") > 0.5
    write_mask(root / "masks" / "hair" / "003.png", lost)
    write_mask(root / "masks" / "bust" / "003.png", person & ~lost)
    return root


def test_true_spheres_render_the_true_masks(tmp_path):
    """Meshes of the exact spheres: the written masks are the analytic masks (up to the icosphere's
    facets), one 32 x 32 PNG per view and kind; stride 2 gives the same size and nearly the same mask."""
    from hairlib.coarse.refined_masks import write_refined_masks

    hair, bust = _sphere_meshes()
    cams = cs.ring_cameras(N_VIEWS, SIZE)
    names = [f"{i:03d}" for i in range(N_VIEWS)]
    inp = cs.write_subject(tmp_path / "s", n_views=N_VIEWS, size=SIZE) / "masks"
    s = write_refined_masks(tmp_path / "c", hair, bust, names, cams, inp)
    for kind in ("hair", "bust", "person"):
        assert sorted(p.name for p in (tmp_path / "c" / "masks_refined" / kind).glob("*.png")) == \
            [f"{n}.png" for n in names]
    for i, (th, tb) in enumerate(_truth()):
        h = read_mask(tmp_path / "c" / "masks_refined" / "hair" / f"{i:03d}.png")
        b = read_mask(tmp_path / "c" / "masks_refined" / "bust" / f"{i:03d}.png")
        assert h.shape == (SIZE, SIZE) and set(np.unique(h)) <= {0.0, 1.0}
        assert _iou(h > 0.5, th) > 0.95 and _iou(b > 0.5, tb) > 0.85
        # the input masks are the exact ones: the summary's IoU is the same figure
        assert s["views"][f"{i:03d}"]["hair_iou_vs_input"] == pytest.approx(_iou(h > 0.5, th))
        assert s["views"][f"{i:03d}"]["split"] == "unsplit" and "hair_iou_vs_truth" not in s["views"][f"{i:03d}"]
    big = 64  # stride 2 at 64 px: rays through the 2 x 2 block centres, nearest up-sampled
    s2 = write_refined_masks(tmp_path / "c2", hair, bust, names, cs.ring_cameras(N_VIEWS, big), tmp_path / "none",
                             stride=2)
    assert s2["stride"] == 2 and s2["views"]["000"]["hair_iou_vs_input"] is None  # no input masks: null
    with pytest.raises(ValueError, match=r"hair/000\.png: mask is 32 x 32 px"):  # 32 px inputs, 64 px cameras
        write_refined_masks(tmp_path / "c3", hair, bust, names, cs.ring_cameras(N_VIEWS, big), inp)
    for n, (th, _) in zip(names, _truth(size=big)):
        h = read_mask(tmp_path / "c2" / "masks_refined" / "hair" / f"{n}.png") > 0.5
        assert h.shape == (big, big) and _iou(h, th) > 0.85


def test_unit_frame_cameras_back_to_metres(subject):
    """Stage I's unit-frame cameras (data.cams) map back to the scene's metric cameras."""
    from hairlib.coarse.data import load_coarse_data
    from hairlib.coarse.refined_masks import metric_cameras_from_unit
    from hairlib.io.scene import load_scene

    data = load_coarse_data(*cs.dirs(subject), FAST, torch.device("cpu"))
    back = metric_cameras_from_unit(data.cams, data.centre, data.radius)
    scene = load_scene(subject / "scene")
    for n, c in zip(data.names, back):
        ref = scene.cameras[scene.names.index(n)]
        assert np.allclose(c.R, ref.R, atol=1e-6) and np.allclose(c.t, ref.t, atol=1e-6)
        assert np.allclose(c.K, ref.K, atol=1e-4) and (c.width, c.height) == (ref.width, ref.height)


def test_coarse_entry_writes_refined_masks(subject, tmp_path):
    """Rule coarse's entry function (grid backend, 200 steps, 8 views) on corrupted inputs: one PNG per view
    and kind at the mask size, the summary's truth IoUs equal those recomputed here from the exact
    masks, the hair IoU against the truth is high, and the view that lost half its hair is repaired."""
    from hairlib.pipeline.coarse import coarse

    out = coarse(*cs.dirs(subject), tmp_path / "coarse", FAST, run_root=tmp_path / "runs")
    mr = out / "masks_refined"
    names = [f"{i:03d}" for i in range(N_VIEWS)]
    for kind in ("hair", "bust", "person"):
        assert sorted(p.stem for p in (mr / kind).glob("*.png")) == names
    s = json.loads((mr / "summary.json").read_text())
    assert {v["split"] for v in s["views"].values()} == {"train", "val"} and s["views"]["001"]["split"] == "val"
    ious = []
    for n, (th, tb) in zip(names, _truth()):
        h = read_mask(mr / "hair" / f"{n}.png")
        p = read_mask(mr / "person" / f"{n}.png") > 0.5
        b = read_mask(mr / "bust" / f"{n}.png") > 0.5
        assert h.shape == (SIZE, SIZE)
        assert not (h > 0.5)[b].any() and np.array_equal(p, (h > 0.5) | b)  # a pixel is hair or bust, never both
        ious.append(_iou(h > 0.5, th))
        assert s["views"][n]["hair_iou_vs_truth"] == pytest.approx(ious[-1])
        given = read_mask(subject / "masks" / "hair" / f"{n}.png") > 0.5
        assert s["views"][n]["hair_iou_vs_input"] == pytest.approx(_iou(h > 0.5, given))
        assert s["views"][n]["input_hair_iou_vs_truth"] == pytest.approx(_iou(given, th))
    assert np.mean(ious) > 0.8  # measured 0.863 (8 views of 32 px, 200 steps)
    v3 = s["views"]["003"]
    # measured: input 0.485 -> refined 0.759 (the other seven views outvote the lost half)
    assert v3["input_hair_iou_vs_truth"] < 0.6 and v3["hair_iou_vs_truth"] > v3["input_hair_iou_vs_truth"] + 0.15
    m = json.loads((out / "metrics.json").read_text())
    assert m["refined_masks"]["means"]["all views"]["hair_iou_vs_truth"] == pytest.approx(np.mean(ious))
    # off: no folder, and the same training run (the setting is not part of the run's key)
    out2 = coarse(*cs.dirs(subject), tmp_path / "coarse_off", replace(FAST, write_refined_masks=False),
                  run_root=tmp_path / "runs")
    assert not (out2 / "masks_refined").exists()
    assert json.loads((out2 / "metrics.json").read_text())["curve"] == m["curve"]


def test_refined_mask_stride_is_validated():
    with pytest.raises(ValueError, match="coarse.refined_mask_stride"):
        replace(FAST, refined_mask_stride=0).validate()


def _fine_cfg(**kw):
    from hairlib.fine.config import PROFILES as FINE

    c = FINE["test"]
    return replace(c, render_resolution=SIZE, losses=replace(c.losses, rgb=False), **kw)


def test_render_loss_reads_the_refined_masks(tmp_path):
    """FineConfig.mask_source: 'input' reads masks/hair, 'refined' reads coarse/masks_refined/hair;
    a missing refined view fails naming its file."""
    from hairlib.coarse.refined_masks import write_refined_masks
    from hairlib.fine.config import FineConfig
    from hairlib.fine.render_loss import build_render_loss
    from hairlib.io.scene import load_scene

    root = cs.write_subject(tmp_path / "s", n_views=N_VIEWS, size=SIZE)
    box = np.zeros((SIZE, SIZE), bool)
    box[4:12, 4:28] = True
    for i in range(N_VIEWS):  # inputs that are no sphere's mask, to tell the sources apart
        write_mask(root / "masks" / "hair" / f"{i:03d}.png", box)
    hair, bust = _sphere_meshes()
    coarse_dir = tmp_path / "coarse"
    coarse_dir.mkdir()
    bust.export(coarse_dir / "bust.ply")
    scene = load_scene(root / "scene")
    write_refined_masks(coarse_dir, hair, bust, scene.names, scene.cameras, root / "masks")
    assert FineConfig().mask_source == "input"
    dev = torch.device("cpu")
    inp, _ = build_render_loss(scene, root / "masks", coarse_dir, _fine_cfg(), 1.0, dev)
    ref, _ = build_render_loss(scene, None, coarse_dir, _fine_cfg(mask_source="refined"), 1.0, dev)
    for i, n in enumerate(scene.names):
        assert np.array_equal(inp.masks[i].numpy() > 0.5, box)
        want = read_mask(coarse_dir / "masks_refined" / "hair" / f"{n}.png")
        assert np.array_equal(ref.masks[i].numpy(), want) and not np.array_equal(want > 0.5, box)
    (coarse_dir / "masks_refined" / "hair" / "002.png").unlink()
    with pytest.raises(ValueError, match=r"masks_refined/hair/002\.png"):
        build_render_loss(scene, root / "masks", coarse_dir, _fine_cfg(mask_source="refined"), 1.0, dev)
    with pytest.raises(ValueError, match="fine.mask_source"):
        from hairlib.profiles import stage_config

        stage_config("fine", "test", {"mask_source": "truth"}, "fine")


def test_neural_renderer_starts_from_the_config_seed(tmp_path):
    """The render loss's neural renderer is initialised from fine.seed, whatever the global RNG holds:
    torch seeds its global generator afresh in every process, so an unseeded renderer made two runs
    of one config two different fits (and a study unlike the rule)."""
    from hairlib.fine.config import PROFILES as FINE
    from hairlib.fine.render_loss import build_render_loss
    from hairlib.io.scene import load_scene

    root = cs.write_subject(tmp_path / "s", n_views=N_VIEWS, size=SIZE)
    for i in range(N_VIEWS):
        write_mask(root / "masks" / "hair" / f"{i:03d}.png", np.ones((SIZE, SIZE), bool))
    coarse_dir = tmp_path / "coarse"
    coarse_dir.mkdir()
    _sphere_meshes()[1].export(coarse_dir / "bust.ply")
    scene = load_scene(root / "scene")
    c = FINE["test"]
    assert c.losses.rgb

    def weights(seed, global_seed):
        torch.manual_seed(global_seed)
        _, mods = build_render_loss(scene, root / "masks", coarse_dir, replace(c, render_resolution=SIZE, seed=seed),
                                    1.0, torch.device("cpu"))
        assert len(mods) == 1
        return torch.cat([p.detach().flatten() for p in mods[0].parameters()])

    state = torch.random.get_rng_state()
    a, b, other = weights(0, 1), weights(0, 2), weights(1, 1)
    assert torch.equal(a, b)
    assert not torch.equal(a, other)
    torch.random.set_rng_state(state)
