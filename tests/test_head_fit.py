"""Head fit on a synthetic subject: accuracy, outputs, initialisation from scratch, view dropping."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hairlib.geometry.similarity import umeyama
from hairlib.head.fit import fit_head, fit_head_dir, triangulate, write_head_fit
from hairlib.head.template import template_head
from hairlib.io.scene import load_scene
from hairlib.io.scene_types import Camera
from hairlib.io.landmarks import Landmarks, save_landmarks
from hairlib.preprocess.landmarks import synthetic_landmarks
from hairlib.synth.subject import SyntheticSubjectConfig, generate_subject

HEAD_Y = -0.12  # model-frame height below which the template is neck/torso (not in FLAME's head)


@pytest.fixture(scope="module")
def subject(tmp_path_factory):
    root = tmp_path_factory.mktemp("subj")
    cfg = SyntheticSubjectConfig(style="straight", length="short", parting="none", num_strands=1000, num_views=8,
                                 width=160, height=160, spp=2, seed=0, shape_std=1.0)
    generate_subject(root, cfg)
    scene = load_scene(root)
    lmk = synthetic_landmarks(scene, noise_px=2.0, seed=0)
    save_landmarks(root / "landmarks", lmk)
    return scene, lmk, np.load(root / "gt" / "head.npz")


@pytest.fixture(scope="module")
def fitted(subject):
    scene, lmk, gt = subject
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = fit_head(scene, lmk, template_head(), device="cpu")
    return fit, [str(w.message) for w in caught]


def test_triangulate_and_umeyama_known_answer(rng):
    X = rng.normal(size=(68, 3)) * 0.05
    cams = []
    for yaw in (-0.4, 0.1, 0.5):
        R = Rotation.from_euler("y", yaw).as_matrix()
        cams.append(Camera(np.array([[400, 0, 100], [0, 400, 100], [0, 0, 1.0]]), R, np.array([0, 0, 0.6]), 200, 200))
    P = np.stack([c.P for c in cams])
    uv = np.stack([c.project(X)[0] for c in cams])
    w = np.ones((3, 68))
    w[1:, 5] = 0  # seen by one view only: not triangulated
    Xt, ok = triangulate(P, uv, w)
    assert not ok[5] and ok.sum() == 67 and np.allclose(Xt[ok], X[ok], atol=1e-9)
    Rg = Rotation.from_rotvec([0.3, -1.0, 0.5]).as_matrix()
    sim = umeyama(X, 1.7 * X @ Rg.T + [1, 2, 3])
    assert np.allclose(sim.R, Rg) and np.isclose(sim.s, 1.7) and np.allclose(sim.t, [1, 2, 3])


def test_accuracy_on_synthetic_subject(subject, fitted):
    scene, lmk, gt = subject
    fit, msgs = fitted
    head = template_head()
    err = np.linalg.norm(fit.vertices - gt["vertices"], axis=1)
    head_err = err[head.v_template[:, 1] > HEAD_Y].mean()
    scalp_err = err[np.unique(head.f[head.scalp_faces])].mean()
    print(f"head-region vertex error {1e3 * head_err:.2f} mm, scalp {1e3 * scalp_err:.2f} mm, "
          f"whole bust {1e3 * err.mean():.2f} mm, views {fit.views_used}, errors {fit.view_errors_px}")
    assert head_err < 3e-3 and scalp_err < 3e-3
    assert abs(fit.scale - 1.0) < 0.02 and np.linalg.norm(fit.rotation) < np.radians(3)
    used = [fit.view_errors_px[n] for n in fit.views_used]
    assert np.all(np.array(used) < 4.0)  # 2 px noise per coordinate: ~2.5 px mean distance
    # views without a face are dropped with a warning naming them
    for i in np.flatnonzero(~lmk.has_face):
        assert any(f"view {scene.names[i]}" in m and "dropped" in m for m in msgs)
        assert np.isnan(fit.view_errors_px[scene.names[i]])


def test_outputs(subject, fitted, tmp_path):
    from hairlib.io.images import read_image
    from hairlib.io.meshes import read_mesh

    fit, _ = fitted
    write_head_fit(tmp_path, fit)
    head = read_mesh(tmp_path / "head.obj")
    assert np.allclose(head.vertices, fit.vertices, atol=1e-8)
    z = np.load(tmp_path / "scalp_uv.npz")
    assert z["uv"].shape == (len(z["vertices"]), 2) and np.all((z["uv"] >= 0) & (z["uv"] <= 1))
    assert "vt " in (tmp_path / "scalp.obj").read_text()[:10_000_000]
    info = json.loads((tmp_path / "fit.json").read_text())
    assert len(info["betas"]) == 10 and set(info["view_errors_px"]) == set(fit.view_errors_px)
    assert info["iterations"]["global"] > 0 and np.isfinite(info["final_loss"])
    M = np.array(info["model_to_world"])
    x = template_head().shaped_vertices(fit.betas)
    assert np.allclose(x @ M[:3, :3].T + M[:3, 3], fit.vertices, atol=1e-9)
    assert read_image(tmp_path / "preview.png").shape[:2] == (160, 160)


def test_converges_from_scratch_in_a_rotated_world(subject):
    scene, lmk, gt = subject
    Rw = Rotation.from_rotvec([0.4, 2.5, -0.7]).as_matrix()  # X' = Rw X + tw
    tw = np.array([0.3, -1.0, 2.0])
    cams = [Camera(c.K, c.R @ Rw.T, c.t - c.R @ Rw.T @ tw, c.width, c.height) for c in scene.cameras]
    moved = type(scene)(scene.names, cams, scene.image_paths, root=scene.root)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_head(moved, lmk, template_head(), stage_iters=(60, 0))
    expect = gt["vertices"] @ Rw.T + tw
    assert np.linalg.norm(fit.vertices - expect, axis=1)[template_head().v_template[:, 1] > HEAD_Y].mean() < 6e-3
    assert np.degrees(Rotation.from_matrix(fit.model_to_world[:3, :3] / fit.scale @ Rw.T).magnitude()) < 3


def test_too_few_views(subject):
    scene, lmk, _ = subject
    face = np.flatnonzero(lmk.has_face)
    keep = np.zeros(len(lmk.names), bool)
    keep[face[0]] = True
    one = Landmarks(lmk.points, lmk.confidence, keep, lmk.names, "synthetic")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ValueError, match="fewer than two views with landmarks"):
            fit_head(scene, one, template_head())
    with pytest.raises(ValueError, match="landmarks are for views"):
        fit_head(scene, Landmarks(lmk.points[:2], lmk.confidence[:2], lmk.has_face[:2], ["a", "b"]), template_head())


def test_metric_scene_reports_the_scale_but_keeps_metres(fitted, tmp_path):
    from hairlib.head import scene_to_metres

    fit, _ = fitted
    assert fit.scene_units == "m" and fit.scene_to_metres == 1.0
    write_head_fit(tmp_path, fit)
    tr = json.loads((tmp_path / "transform.json").read_text())
    assert tr["scene_units"] == "m" and not tr["applied"] and scene_to_metres(tmp_path) == 1.0
    assert tr["fit_scale"] == pytest.approx(fit.scale) and tr["head_fit_scene_to_metres"] == pytest.approx(1 / fit.scale)
    assert abs(tr["head_fit_scene_to_metres"] - 1.0) < 0.02  # reported: ~1 on a metric synthetic scene


def test_sfm_scene_scale_direction(subject, tmp_path):
    """A scene k times larger than metres, marked as SfM units: the fit's scale is k and
    scene_to_metres = 1 / k brings the fitted head back onto the true one in metres."""
    from hairlib.head import points_to_metres, scene_to_metres, strands_to_metres
    from hairlib.head.fit import read_transform
    from hairlib.io.strandset import StrandSet

    scene, _, gt = subject
    lmk = synthetic_landmarks(scene, noise_px=2.0, seed=0)  # fresh: test_too_few_views edits the shared one
    k = 3.7  # X_sfm = k X_metres: same pixels, camera translations times k
    cams = [Camera(c.K, c.R, k * c.t, c.width, c.height) for c in scene.cameras]
    sfm = type(scene)(scene.names, cams, scene.image_paths, root=scene.root, meta={"scene_units": "sfm"})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_head(sfm, lmk, template_head(), stage_iters=(60, 40))
    assert fit.scene_units == "sfm" and fit.scale == pytest.approx(k, rel=0.02)
    assert fit.scene_to_metres == pytest.approx(1.0 / fit.scale, rel=1e-12)
    write_head_fit(tmp_path, fit)
    assert scene_to_metres(tmp_path) == pytest.approx(1.0 / k, rel=0.02)
    head_m = points_to_metres(fit.vertices, tmp_path)
    err = np.linalg.norm(head_m - gt["vertices"], axis=1)[template_head().v_template[:, 1] > HEAD_Y].mean()
    assert err < 4e-3, err
    toy = StrandSet.from_array(np.full((2, 3, 3), k, np.float32))
    assert np.allclose(strands_to_metres(toy, tmp_path).points, k * scene_to_metres(tmp_path), rtol=1e-6)
    tr = json.loads((tmp_path / "transform.json").read_text())
    M = np.array(tr["model_to_metres"])  # model metres -> metric scene frame: a rigid motion (scale ~1)
    assert abs(np.cbrt(np.linalg.det(M[:3, :3])) - 1.0) < 0.02
    # bad inputs name the file or key
    (tmp_path / "transform.json").write_text(json.dumps({**tr, "scene_to_metres": -1}))
    with pytest.raises(ValueError, match="transform.json: key 'scene_to_metres'"):
        read_transform(tmp_path)
    with pytest.raises(ValueError, match="transform.json: not found"):
        scene_to_metres(tmp_path / "nothing")
    odd = type(scene)(scene.names, cams, scene.image_paths, root=scene.root, meta={"scene_units": "mm"})
    with pytest.raises(ValueError, match="scene.json: key 'scene_units'"):
        fit_head(odd, lmk, template_head())


def test_silhouette_masks_come_from_the_masks_folder(subject, tmp_path):
    """The silhouette term reads results/{subject}/masks/{bust,person}/ (the masks rule's output) and
    nothing else: a missing view file stops the fit naming the view and the file, before fitting."""
    import shutil

    scene, lmk, _ = subject
    root = scene.root
    masks = tmp_path / "masks"
    for kind, src in (("bust", scene.bust_mask_paths), ("person", scene.bust_mask_paths)):
        (masks / kind).mkdir(parents=True)
        for p in src:
            shutil.copy(p, masks / kind / p.name)
    (masks / "person" / "003.png").unlink()
    with pytest.raises(ValueError, match=r"view 003: person mask .*masks/person/003\.png not found"):
        fit_head_dir(root, root / "landmarks", tmp_path / "head", masks_dir=masks, silhouette=True, device="cpu")
    with pytest.raises(ValueError, match="needs masks_dir"):
        fit_head_dir(root, root / "landmarks", tmp_path / "head", masks_dir=None, silhouette=True, device="cpu")
    with pytest.raises(ValueError, match="silhouette=True needs bust_masks and person_masks"):
        fit_head(scene, lmk, template_head(), silhouette=True)
