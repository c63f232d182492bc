"""A `video` subject through the Snakemake workflow (issue #4): synthetic_video -> frames -> colmap ->
masks -> landmarks -> head, and the metric scale that the head fit recovers for the SfM scene.

The synthetic orbit video knows its true cameras, so the true SfM-to-metres factor is the scale of
the Sim(3) from the SfM camera centres to the true ones (scene.json "ground_truth"); the head fit's
factor (head/transform.json "scene_to_metres" = 1 / fit scale) must match it within 5%. Bad video
input stops the run before any job (or at the frames rule) naming the config key and the file,
and nothing already in results/ is lost.
"""

from __future__ import annotations

import json
import subprocess
import warnings
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from hairlib.head import points_to_metres, scene_to_metres
from hairlib.io.scene import load_scene
from hairlib.preprocess.landmarks import load_landmarks
from hairlib.synth.video import load_orbit_video, write_mp4

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))
#: test-sized orbit video: 22 frames at 320x240 over 200 deg, frames 4 and 11 motion-blurred
VIDEO = {"num_frames": 22, "width": 320, "height": 240, "arc_deg": 200, "num_strands": 300, "blurred": [4, 11],
         "seed": 0}
NUM_SELECTED = 16


def _run(workdir: Path, cfg: dict, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    (workdir / "config.yaml").write_text(yaml.safe_dump(cfg))
    cmd = [SNAKEMAKE, "--snakefile", str(REPO / "Snakefile"), "--directory", str(workdir), "--cores", "2", *args]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=workdir,
                       env={**__import__("os").environ, "OMP_NUM_THREADS": "1"})
    if check and p.returncode != 0:
        raise AssertionError(f"snakemake failed ({p.returncode}):\n{p.stdout[-4000:]}\n{p.stderr[-4000:]}")
    return p


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    work = tmp_path_factory.mktemp("video_wf")
    cfg = {"profile": "test", "device": "cpu",
           "subjects": [{"id": "v", "kind": "video", "synthetic_video": VIDEO, "video": {"num_frames": NUM_SELECTED}}]}
    _run(work, cfg, "results/v/head", "results/v/masks")
    return work, cfg


@pytest.mark.slow
def test_video_subject_end_to_end(run):
    work, cfg = run
    res = work / "results" / "v"
    scene = load_scene(res / "scene")
    meta = scene.meta
    assert meta["source"] == "video" and meta["scene_units"] == "sfm" and meta["sfm_to_metres"] is None
    # frames: the blurred frames were skipped; >= 90% of the selected frames registered
    src = [v["source_frame"] for v in meta["views"]]
    assert meta["sfm"]["num_frames"] == NUM_SELECTED and not set(src) & set(VIDEO["blurred"])
    assert scene.num_views >= 0.9 * NUM_SELECTED and (work / "results/v/colmap/colmap/sparse/cameras.bin").is_file()
    gt = meta["ground_truth"]
    assert gt["rotation_error_median_deg"] < 1.0 and gt["centre_error_median_m"] < 0.01 * 0.75, gt
    # the rendered masks travelled into the scene and through the 'provided' mask backend
    assert scene.hair_mask_paths is not None and len(scene.hair_mask_paths) == scene.num_views
    assert len(list((res / "masks" / "hair").glob("*.png"))) == scene.num_views
    # head fit done; its metric factor matches the true one within 5%
    fit = json.loads((res / "head" / "fit.json").read_text())
    assert len(fit["views_used"]) >= 2 and fit["mean_error_px"] < 5.0
    tr = json.loads((res / "head" / "transform.json").read_text())
    f = scene_to_metres(res / "head")
    assert tr["scene_units"] == "sfm" and tr["applied"] and f == pytest.approx(1.0 / fit["scale"], rel=1e-12)
    ratio = f / gt["sfm_to_metres"]
    print(f"scene_to_metres {f:.6g}, true {gt['sfm_to_metres']:.6g}, ratio {ratio:.4f}; "
          f"{scene.num_views}/{NUM_SELECTED} registered; head-fit error {fit['mean_error_px']:.2f} px")
    assert abs(ratio - 1.0) < 0.05
    # the fitted head, converted to metres, has the true head's size (template at rest: 1.0)
    from hairlib.io.meshes import read_mesh

    head_m = points_to_metres(read_mesh(res / "head" / "head.obj").vertices, res / "head")
    true_v = np.load(res / "source" / "gt" / "head.npz")["vertices"]
    size = np.linalg.norm(head_m - head_m.mean(0), axis=1).mean() / np.linalg.norm(true_v - true_v.mean(0), axis=1).mean()
    assert abs(size - 1.0) < 0.05, size
    # logs and benchmarks of every rule of the chain
    for rule in ("synthetic_video", "frames", "colmap", "masks", "landmarks", "head"):
        assert (work / "logs" / rule / "v.log").is_file() and (work / "results" / "benchmarks" / rule / "v.tsv").is_file(), rule
    p = _run(work, cfg, "results/v/head", "results/v/masks", "-n")
    assert "Nothing to be done" in p.stdout + p.stderr


@pytest.mark.slow
def test_video_landmarks_match_the_true_cameras(run):
    """The ground truth mapped into the SfM frame projects through the SfM cameras where the true
    cameras put it in the frames: the landmark input of the head fit is the image content."""
    work, _ = run
    res = work / "results" / "v"
    scene = load_scene(res / "scene")
    video = load_orbit_video(res / "source")
    lmk = load_landmarks(res / "landmarks")
    X_true = np.load(res / "source" / "gt" / "head.npz")["landmarks3d"]  # metres, true frame
    X_sfm = np.load(res / "scene" / "gt" / "head.npz")["landmarks3d"]  # the same, mapped into the SfM frame
    geo, noise = [], []
    for i, v in enumerate(scene.meta["views"]):
        if not lmk.has_face[i]:
            continue
        vis = lmk.confidence[i] > 0
        sfm_uv = scene.cameras[i].project(X_sfm)[0][vis]
        geo.append(np.linalg.norm(sfm_uv - video.cameras[v["source_frame"]].project(X_true)[0][vis], axis=1))
        noise.append(np.linalg.norm(lmk.points[i][vis] - sfm_uv, axis=1))
    geo, noise = np.concatenate(geo), np.concatenate(noise)
    f = scene.cameras[0].K[0, 0]
    print(f"SfM vs true projection of the landmarks: median {np.median(geo):.2f} px "
          f"(1 deg = {f * np.tan(np.radians(1)):.1f} px); landmark noise median {np.median(noise):.2f} px")
    assert len(geo) > 100
    assert np.median(geo) < f * np.tan(np.radians(1.0))  # within the SfM accuracy target (1 deg)
    assert 1.5 < np.median(noise) < 3.2  # the backend's 2 px noise per coordinate (Rayleigh median 2.35 px)
    # independent of the Sim(3): landmarks where the TRUE cameras put them in the frames (what a
    # perfect detector sees); the fit's scale then comes from the SfM geometry alone
    from hairlib.head.fit import fit_head
    from hairlib.head.template import template_head
    from hairlib.preprocess.landmarks import Landmarks

    true_uv = np.stack([video.cameras[v["source_frame"]].project(X_true)[0] for v in scene.meta["views"]])
    seen = Landmarks(np.where(lmk.has_face[:, None, None], true_uv, np.nan), lmk.confidence.copy(),
                     lmk.has_face.copy(), list(lmk.names), "true projection")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_head(scene, seen, template_head(), stage_iters=(60, 0))
    ratio = fit.scene_to_metres / scene.meta["ground_truth"]["sfm_to_metres"]
    print(f"head fit on true-camera landmarks: scene_to_metres / truth = {ratio:.4f}")
    assert abs(ratio - 1.0) < 0.05


def test_bad_video_stops_before_any_job(tmp_path):
    keep = tmp_path / "results" / "other" / "keep.txt"
    keep.parent.mkdir(parents=True)
    keep.write_text("earlier result")
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(b"this is not a video" * 100)
    for path, msg in ((tmp_path / "missing.mp4", "does not exist"), (bad, "unreadable video")):
        cfg = {"profile": "test", "subjects": [{"id": "v", "kind": "video", "path": str(path)}]}
        p = _run(tmp_path, cfg, "results/v/frames", "-n", check=False)
        out = p.stdout + p.stderr
        assert p.returncode != 0 and "subjects[v].path" in out and path.name in out and msg in out, out[-2000:]
    cfg = {"profile": "test", "subjects": [{"id": "v", "kind": "video"}]}
    p = _run(tmp_path, cfg, "-n", check=False)
    assert p.returncode != 0 and "subjects[v].path" in p.stdout + p.stderr
    assert keep.read_text() == "earlier result" and not (tmp_path / "results" / "v").exists()


def test_textureless_video_stops_at_the_frames_rule(tmp_path):
    keep = tmp_path / "results" / "other" / "keep.txt"
    keep.parent.mkdir(parents=True)
    keep.write_text("earlier result")
    blank = write_mp4(tmp_path / "blank.mp4", [np.full((96, 128, 3), 90, np.uint8)] * 12, 10.0)
    assert blank is not None
    cfg = {"profile": "test", "subjects": [{"id": "b", "kind": "video", "path": str(blank)}]}
    p = _run(tmp_path, cfg, "results/b/frames", check=False)
    log = (tmp_path / "logs" / "frames" / "b.log").read_text()
    assert p.returncode != 0 and str(blank) in log and "usable frames" in log and "try" in log
    assert keep.read_text() == "earlier result"
    assert not (tmp_path / "results" / "b" / "frames").exists()
    assert not list((tmp_path / "results" / "b").glob(".frames.tmp-*"))
