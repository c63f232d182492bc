"""hairlib.geometry.metric: a video-like scene in SfM units read back in metres through transform.json.

The fixture is a tiny metric scene (look-at rig around a head-sized sphere) written a second time
in "SfM units" (every length divided by a known factor, scene.json scene_units "sfm"), with a
head folder whose transform.json holds that factor: the metric scene read from the SfM copy must
match the original cameras, bounding sphere, projections, ground truth and head meshes.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from hairlib.geometry.cameras import CameraBatch
from hairlib.geometry.metric import gt_to_metric, load_metric_scene, metric_head
from hairlib.geometry.rays import bounding_sphere
from hairlib.geometry.rigs import intrinsics, look_at_rig
from hairlib.geometry.similarity import Sim3
from hairlib.io.cameras import normalisation_from_sphere
from hairlib.io.meshes import write_mesh
from hairlib.io.scene import load_scene, write_scene
from hairlib.io.scene_types import Camera

METRES_PER_SFM = 0.037  # scene_to_metres of the SfM copy: 1 SfM unit = 3.7 cm


def _write(root, cams, S, meta, rng, gt_vertices):
    imgs = [rng.integers(0, 255, (c.height, c.width, 3), dtype=np.uint8) for c in cams]
    masks = [np.pad(np.ones((c.height - 8, c.width - 8)), 4) for c in cams]
    write_scene(root, images=imgs, cameras=cams, scale_mat=S, meta=meta, hair_masks=masks, bust_masks=masks)
    write_mesh(root / "gt" / "bust.obj", gt_vertices, np.array([[0, 1, 2], [0, 2, 3]]))


@pytest.fixture()
def scenes(tmp_path, rng):
    centre, radius = np.array([0.01, 0.05, -0.02]), 0.19
    metric_cams = look_at_rig([(a, 10.0) for a in range(0, 360, 60)], centre, 0.7, intrinsics(80, 64, 35.0), 80, 64)
    gt = centre + rng.normal(size=(4, 3)) * 0.05
    _write(tmp_path / "metric", metric_cams, normalisation_from_sphere(centre, radius), {}, rng, gt)
    # the SfM copy: X_sfm = X_m / f in the same axes (a video scene's world, up to the Sim(3) SfM chose)
    f = METRES_PER_SFM
    sfm_cams = [Camera(c.K, c.R, c.t / f, c.width, c.height) for c in metric_cams]
    _write(tmp_path / "sfm", sfm_cams, normalisation_from_sphere(centre / f, radius / f),
           {"scene_units": "sfm", "sfm_to_metres": None}, rng, gt / f)
    head = tmp_path / "head"
    head.mkdir()
    (head / "transform.json").write_text(json.dumps({"scene_units": "sfm", "scene_to_metres": f}))
    hv = gt / f
    write_mesh(head / "head.obj", hv, np.array([[0, 1, 2], [0, 2, 3]]))
    np.savez(head / "scalp_uv.npz", vertices=hv[:3], faces=np.array([[0, 1, 2]]), uv=np.zeros((3, 2)))
    masks = tmp_path / "masks"
    for kind in ("hair", "bust", "person"):
        (masks / kind).mkdir(parents=True)
        for i in range(len(metric_cams)):
            (masks / kind / f"{i:03d}.png").write_bytes((tmp_path / "sfm" / "masks" / "hair" / f"{i:03d}.png").read_bytes())
    return tmp_path, gt


def test_metric_scene_matches_the_original(scenes, rng):
    root, gt = scenes
    ref = load_scene(root / "metric")
    m = load_metric_scene(root / "sfm", root / "head", root / "masks")
    assert m.meta["scene_to_metres"] == pytest.approx(METRES_PER_SFM) and m.meta["scene_units"] == "m"
    assert m.meta["source_scene_units"] == "sfm"
    for a, b in zip(m.cameras, ref.cameras):
        np.testing.assert_allclose(a.t, b.t, atol=1e-9)
        np.testing.assert_allclose(a.R, b.R, atol=1e-12)
        np.testing.assert_allclose(a.center, b.center, atol=1e-9)
    np.testing.assert_allclose(m.scale_mat, ref.scale_mat, atol=1e-9)
    c, r = bounding_sphere(m.scale_mat)
    assert r == pytest.approx(0.19)
    # metric points project to the same pixels and depths in both (numpy and torch cameras)
    X = np.array([0.01, 0.05, -0.02]) + rng.normal(size=(20, 3)) * 0.08
    uv_m, z_m = CameraBatch.from_cameras(m.cameras, dtype=torch.float64).project(torch.as_tensor(X))
    uv_r, z_r = CameraBatch.from_cameras(ref.cameras, dtype=torch.float64).project(torch.as_tensor(X))
    np.testing.assert_allclose(uv_m.numpy(), uv_r.numpy(), atol=1e-6)
    np.testing.assert_allclose(z_m.numpy(), z_r.numpy(), atol=1e-9)
    # and an SfM point maps to the metric point it is: same pixel in the SfM scene as in the metric one
    sfm = load_scene(root / "sfm")
    uv_s, _ = sfm.cameras[2].project(X / METRES_PER_SFM)
    np.testing.assert_allclose(uv_s, m.cameras[2].project(X)[0], atol=1e-6)
    # ground truth: file coordinates (SfM units) times gt_scale are the metric ones
    from hairlib.io.meshes import read_mesh

    np.testing.assert_allclose(gt_to_metric(m, read_mesh(m.gt_bust).vertices), gt, atol=1e-6)
    # masks come from the masks rule's folder, not the scene's
    assert all(p.parent == root / "masks" / "hair" for p in m.hair_mask_paths)
    assert len(m.meta["person_mask_paths"]) == m.num_views


def test_metric_head_and_metric_scene_without_scaling(scenes):
    root, gt = scenes
    h = metric_head(root / "head")
    np.testing.assert_allclose(h.vertices, gt, atol=1e-6)
    np.testing.assert_allclose(h.scalp_vertices, gt[:3], atol=1e-6)
    assert h.scene_to_metres == pytest.approx(METRES_PER_SFM)
    # a metric scene with scene_to_metres 1 comes back unchanged; no masks_dir = no mask paths at all
    (root / "head1").mkdir()
    (root / "head1" / "transform.json").write_text(json.dumps({"scene_units": "m", "scene_to_metres": 1.0}))
    m = load_metric_scene(root / "metric", root / "head1")
    ref = load_scene(root / "metric")
    assert m.hair_mask_paths is None and m.bust_mask_paths is None and "person_mask_paths" not in m.meta
    np.testing.assert_allclose(np.stack([c.t for c in m.cameras]), np.stack([c.t for c in ref.cameras]))
    # a Sim(3) view of the same fact: X_metres = Sim3(f, I, 0) X_scene
    f = Sim3(METRES_PER_SFM, np.eye(3), np.zeros(3))
    np.testing.assert_allclose(f.apply(load_scene(root / "sfm").cameras[0].center), ref.cameras[0].center, atol=1e-9)


def test_metric_scene_errors_name_the_file(scenes):
    root, _ = scenes
    with pytest.raises(ValueError, match=r"transform.json: scene_units 'sfm' but .*scene.json says 'm'"):
        load_metric_scene(root / "metric", root / "head")
    (root / "masks" / "bust" / "004.png").unlink()
    with pytest.raises(ValueError, match=r"view 004: bust mask .*004\.png not found"):
        load_metric_scene(root / "sfm", root / "head", root / "masks")
    with pytest.raises(ValueError, match="transform.json: not found"):
        load_metric_scene(root / "sfm", root / "nowhere")
