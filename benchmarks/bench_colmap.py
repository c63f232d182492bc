"""Time COLMAP structure from motion on 60 video frames at 540 px height, pycolmap vs the colmap CLI.

    python benchmarks/bench_colmap.py --frames 60 --height 540 --json benchmarks/reports/colmap_60x540.json

Target (2-core CPU): pycolmap SfM of 60 frames at 540 px under 10 minutes. The frames are a
synthetic orbit video (``hairlib.synth.video``, closed 360 deg orbit, no blur) rendered first (or
taken from ``--frames-dir``). In the same run the ``colmap`` command-line program (Debian package
``colmap``) runs feature_extractor, exhaustive_matcher and mapper on the same frames with
``--SiftExtraction.use_gpu 0 --SiftMatching.use_gpu 0``: registered frames, wall and CPU time, and
the time ratio are reported. Wall and CPU times are both recorded because the machine may be
shared: the load average before and after each step goes into the JSON.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _machine() -> dict:
    model = ""
    try:
        model = next(ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    import pycolmap

    return {"platform": platform.platform(), "python": sys.version.split()[0], "cpu_count": os.cpu_count(),
            "cpu_model": model, "pycolmap": str(pycolmap.__version__)}


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _timed(fn) -> tuple[object, dict]:
    load0 = os.getloadavg()[0]
    c0, t0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, {"wall_s": round(time.perf_counter() - t0, 2), "cpu_s": round(time.process_time() - c0, 2),
                 "load_before": round(load0, 2), "load_after": round(os.getloadavg()[0], 2)}


def run_pycolmap(frames: Path, work: Path, matcher: str, threads: int) -> dict:
    from hairlib.preprocess.colmap import run_sfm

    try:
        res, t = _timed(lambda: run_sfm(frames, work, matcher=matcher, num_threads=threads))
    except ValueError as e:
        return {"error": str(e)}
    s = res.stats
    return {**t, "registered": s["num_registered"], "points3d": s["num_points3d"],
            "reprojection_px": round(s["mean_reprojection_error_px"], 3),
            "steps_s": {k: s[k] for k in ("extract_s", "match_s", "map_s", "undistort_s")}}


def run_cli(frames: Path, work: Path, threads: int) -> dict:
    exe = shutil.which("colmap")
    if exe is None:
        return {"error": "colmap not on PATH (apt-get update && apt-get install -y colmap)"}
    work.mkdir(parents=True, exist_ok=True)
    db, out = work / "database.db", work / "sparse"
    out.mkdir(exist_ok=True)
    steps = [
        ("feature_extractor", ["--database_path", db, "--image_path", frames, "--ImageReader.single_camera", "1",
                               "--ImageReader.camera_model", "SIMPLE_RADIAL", "--SiftExtraction.use_gpu", "0",
                               "--SiftExtraction.num_threads", str(threads)]),
        ("exhaustive_matcher", ["--database_path", db, "--SiftMatching.use_gpu", "0",
                                "--SiftMatching.num_threads", str(threads)]),
        ("mapper", ["--database_path", db, "--image_path", frames, "--output_path", out,
                    "--Mapper.num_threads", str(threads)]),
    ]
    res: dict = {"steps": {}}
    version = subprocess.run([exe, "help"], capture_output=True, text=True)
    res["version"] = (version.stdout or version.stderr).strip().splitlines()[0] if (version.stdout or version.stderr) else "?"
    load0, c0, t0 = os.getloadavg()[0], _children_cpu(), time.perf_counter()
    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen"}
    for name, args in steps:
        s0 = time.perf_counter()
        p = subprocess.run([exe, name, *map(str, args)], capture_output=True, text=True, env=env)
        res["steps"][name] = round(time.perf_counter() - s0, 2)
        if p.returncode != 0:
            res["error"] = f"colmap {name} exited {p.returncode}: {(p.stderr or p.stdout)[-800:]}"
            return res
    res.update({"wall_s": round(time.perf_counter() - t0, 2), "cpu_s": round(_children_cpu() - c0, 2),
                "load_before": round(load0, 2), "load_after": round(os.getloadavg()[0], 2)})
    models = sorted(d for d in out.iterdir() if d.is_dir())
    best = 0
    for d in models:
        try:
            import pycolmap

            best = max(best, pycolmap.Reconstruction(d).num_reg_images())
        except Exception:  # noqa: BLE001 - fall back to the CLI's own analyser
            a = subprocess.run([exe, "model_analyzer", "--path", str(d)], capture_output=True, text=True, env=env)
            for ln in (a.stdout + a.stderr).splitlines():
                if "Registered images" in ln:
                    best = max(best, int(ln.split(":")[-1].strip()))
    res.update({"models": len(models), "registered": best})
    return res


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--height", type=int, default=540)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--frames-dir", type=Path, default=None, help="use these frames instead of rendering")
    ap.add_argument("--no-cli", action="store_true", help="skip the colmap command-line run")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    report: dict = {"machine": _machine(), "frames": args.frames, "threads": args.threads,
                    "note": "2-core CPU shared with other engineers: compare cpu_s, see load averages"}
    with tempfile.TemporaryDirectory(prefix="bench_colmap_") as tmp:
        tmp = Path(tmp)
        frames = args.frames_dir
        if frames is None:
            from hairlib.synth.video import OrbitVideoConfig, render_orbit_video

            h = int(args.height)
            cfg = OrbitVideoConfig(num_frames=args.frames, width=int(round(h * 4 / 3)), height=h, arc_deg=360.0,
                                   blurred=(), spp=2)
            video, t = _timed(lambda: render_orbit_video(cfg, tmp / "video", mp4=False))
            frames = video.frames_dir
            report["render"] = {**t, "width": cfg.width, "height": cfg.height}
        names = sorted(p.name for p in frames.iterdir() if p.suffix.lower() in (".png", ".jpg", ".jpeg"))
        report["num_frames"] = len(names)
        report["pycolmap_exhaustive"] = run_pycolmap(frames, tmp / "py_exh", "exhaustive", args.threads)
        _save(args.json, report)  # partial results survive an interrupted run
        report["pycolmap_sequential"] = run_pycolmap(frames, tmp / "py_seq", "sequential", args.threads)
        _save(args.json, report)
        if not args.no_cli:
            report["colmap_cli_exhaustive"] = run_cli(frames, tmp / "cli", args.threads)
            cli, py = report["colmap_cli_exhaustive"], report["pycolmap_exhaustive"]
            if "wall_s" in cli and "wall_s" in py:
                report["time_ratio_pycolmap_over_cli"] = {"wall": round(py["wall_s"] / cli["wall_s"], 3),
                                                          "cpu": round(py["cpu_s"] / max(cli["cpu_s"], 1e-9), 3)}
    py = report["pycolmap_exhaustive"]
    report["target_under_10_min"] = bool(py.get("wall_s", np.inf) < 600)
    print(json.dumps(report, indent=2))
    _save(args.json, report)
    return report


def _save(path: Path | None, report: dict) -> None:
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
