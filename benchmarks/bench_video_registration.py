"""Video path accuracy: frames -> COLMAP -> normalised scene -> head fit on a synthetic orbit video.

    python benchmarks/bench_video_registration.py --select 24 \
        --json benchmarks/reports/video_registration_24.json

The video is ``config/video_example.yaml``'s (``hairlib.synth.video``: 36 frames of 320 x 240, 1500
strands, frames 5, 12, 20, 29 motion-blurred, seed 0). ``--select`` frames are chosen
(``hairlib.preprocess.frames.select_frames``, spread in time, blurred ones skipped) and registered
by pycolmap (sequential matching, ``build_video_scene`` with the video's truth). Reported: the
share of selected frames registered; after a Sim(3) (Umeyama) alignment of the SfM camera
centres to the true ones, the median rotation error (deg) and the median camera-centre error as
a share of the orbit radius; the focal length error; and the metric factor the head fit finds
(synthetic landmarks with 2 px noise, the workflow's backend for this video) over the true
``sfm_to_metres``. Targets (issue #4): >= 90 % registered, < 1 deg, < 1 %.
tests/test_colmap.py and tests/test_video_workflow.py check the same quantities with the targets
as bounds.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402


def rotation_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(Ra @ Rb.T) - 1) / 2, -1, 1))))


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--select", type=int, default=24, help="frames to select from the 36-frame video")
    ap.add_argument("--threads", type=int, default=2, help="COLMAP threads")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)

    from hairlib.geometry.similarity import umeyama
    from hairlib.head.fit import fit_head
    from hairlib.head.template import template_head
    from hairlib.preprocess.frames import select_frames
    from hairlib.preprocess.landmarks import synthetic_landmarks
    from hairlib.preprocess.normalise import build_video_scene
    from hairlib.synth.video import OrbitVideoConfig, render_orbit_video

    cfg = OrbitVideoConfig(num_frames=36, width=320, height=240, num_strands=1500, blurred=(5, 12, 20, 29), seed=0)
    timing = {}
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        t0 = time.perf_counter()
        video = render_orbit_video(cfg, d / "source")
        timing["render_s"] = round(time.perf_counter() - t0, 1)
        t0 = time.perf_counter()
        select_frames(video.video_path, d / "frames", args.select)
        timing["frames_s"] = round(time.perf_counter() - t0, 1)
        t0 = time.perf_counter()
        scene = build_video_scene(d / "frames", d / "scene", work_dir=d / "work", truth_dir=d / "source",
                                  matcher="sequential", num_threads=args.threads, overwrite=True)
        timing["colmap_s"] = round(time.perf_counter() - t0, 1)
        src = [v["source_frame"] for v in scene.meta["views"]]
        true = [video.cameras[i] for i in src]
        sim = umeyama(np.stack([c.center for c in scene.cameras]), np.stack([c.center for c in true]))
        centres = sim.s * np.stack([c.center for c in scene.cameras]) @ sim.R.T + sim.t
        c_err = np.linalg.norm(centres - np.stack([c.center for c in true]), axis=1)
        r_err = [rotation_deg(c.R @ sim.R.T, t.R) for c, t in zip(scene.cameras, true)]
        lmk = synthetic_landmarks(scene, noise_px=2.0, seed=0)
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = fit_head(scene, lmk, template_head(), device="cpu")
        timing["head_fit_s"] = round(time.perf_counter() - t0, 1)
        truth = scene.meta["ground_truth"]["sfm_to_metres"]
        n_sel = scene.meta["sfm"]["num_frames"]
        report = {
            "benchmark": "video registration (synthetic orbit)",
            "command": "python benchmarks/bench_video_registration.py " + " ".join(argv if argv is not None else sys.argv[1:]),
            "video": {"num_frames": cfg.num_frames, "width": cfg.width, "height": cfg.height, "blurred": list(cfg.blurred)},
            "selected": n_sel, "registered": scene.num_views, "registered_share": round(scene.num_views / n_sel, 4),
            "blurred_selected": sorted(set(src) & set(cfg.blurred)),
            "rotation_median_deg": round(float(np.median(r_err)), 4),
            "centre_median_share_of_radius": round(float(np.median(c_err)) / video.orbit_radius, 5),
            "focal_rel_error": round(float(scene.cameras[0].K[0, 0] / video.cameras[0].K[0, 0] - 1), 5),
            "metric_factor_over_truth": round(float(fit.scene_to_metres / truth), 5),
            "targets": {"registered_share": ">= 0.9", "rotation_median_deg": "< 1", "centre_median_share_of_radius": "< 0.01"},
            "timing": timing, "machine": machine_info(),
        }
    print({k: v for k, v in report.items() if k not in ("machine",)})
    return write_json(args.json, report)


if __name__ == "__main__":
    main()
