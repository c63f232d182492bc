"""Rule entry points of hairlib.pipeline on tiny generated subjects: import of H3DS and
multiview folders, baselines, evaluation files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hairlib.pipeline import evaluate as pe, scene as ps
from hairlib.io.scene import load_scene
from hairlib.io.strands import read_strands

SETTINGS = dict(style="straight", length="short", parting="left", num_strands=1000, num_views=3, width=96,
                height=80, spp=2, seed=11, rig="mixed")


@pytest.fixture(scope="module")
def subjects(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("subjects")
    return {
        "scene": ps.synthetic_subject(root / "scene", SETTINGS),
        "h3ds": ps.synthetic_subject(root / "h3ds", SETTINGS, layout="h3ds"),
    }


def test_synthetic_subject_is_atomic_and_complete(subjects) -> None:
    scene_dir = subjects["scene"]
    assert not list(scene_dir.parent.glob(".scene.tmp-*"))  # the temporary folder was renamed away
    scene = load_scene(scene_dir, require_masks=True)
    assert scene.num_views == 3 and scene.cameras[0].width == 96 and scene.cameras[0].height == 80
    assert read_strands(scene_dir / "gt/strands.hair").num_strands == 1000


def test_import_h3ds_converts_to_metres(subjects, tmp_path: Path) -> None:
    out = ps.import_scene(subjects["h3ds"], "h3ds", tmp_path / "imported")
    native = load_scene(subjects["scene"])
    imported = load_scene(out)
    assert imported.num_views == native.num_views
    for a, b in zip(native.cameras, imported.cameras):  # same cameras, back in metres
        np.testing.assert_allclose(a.K, b.K, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(a.R, b.R, atol=1e-6)
        np.testing.assert_allclose(a.t, b.t, atol=1e-6)
    assert len(imported.meta["person_mask_paths"]) == 3  # H3DS full-head masks kept as masks/person
    scan = (out / "gt/scan.obj").read_text().split("\n")
    v = np.array([list(map(float, line.split()[1:4])) for line in scan if line.startswith("v ")])
    assert 0.1 < np.ptp(v, axis=0).max() < 1.0  # metres, not millimetres


def test_import_multiview_keeps_ground_truth(subjects, tmp_path: Path) -> None:
    out = ps.import_scene(subjects["scene"], "multiview", tmp_path / "mv")
    assert pe.find_gt_strands(out).name == "strands.hair"
    assert load_scene(out).hair_mask_paths is not None


def test_import_rejects_unknown_kind(subjects, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="video"):
        ps.import_scene(subjects["scene"], "video", tmp_path / "x")


def test_baselines_and_evaluation(subjects, tmp_path: Path) -> None:
    scene = subjects["scene"]
    gt = pe.baseline(scene, "gt", tmp_path / "gt/strands.hair")
    off = pe.baseline(scene, "gt_offset", tmp_path / "off/strands.hair", offset_mm=2.5, direction=(0, 0, 2))
    d = read_strands(off).points - read_strands(gt).points
    np.testing.assert_allclose(d, np.broadcast_to([0, 0, 0.0025], d.shape), atol=1e-6)
    df = pe.evaluate(off, scene, "s", "gt_offset", tmp_path / "eval.csv", {"max_strands": 1000})
    assert (tmp_path / "eval.csv").is_file() and not list(tmp_path.glob("*.tmp.csv"))
    on_disk = pd.read_csv(tmp_path / "eval.csv")
    assert list(on_disk.columns) == list(df.columns)
    assert on_disk.set_index("d_mm").loc[3.0, "fscore"] == pytest.approx(100.0)
    with pytest.raises(ValueError, match="offset_direction"):
        pe.baseline(scene, "gt_offset", tmp_path / "bad.hair", direction=(0, 0, 0))
    with pytest.raises(ValueError, match="unknown method"):
        pe.baseline(scene, "oracle", tmp_path / "bad.hair")


def test_missing_ground_truth_is_named(tmp_path: Path) -> None:
    (tmp_path / "gt").mkdir()
    with pytest.raises(ValueError, match="no ground-truth strands"):
        pe.find_gt_strands(tmp_path)
