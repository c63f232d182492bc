"""Time Gabor orientation maps: the "fft" and "direct" methods on the same image, same run.

    python benchmarks/bench_orientation.py --size 512 --repeats 3 --json results/bench_orientation.json

Target (2-core CPU): 512 x 512 in under 0.5 s with the FFT method (180 kernels, paper settings).
The image is a fixed random smoothed-noise texture (RGB uint8). "fft" is timed warm (kernel
spectra cached, as when a scene folder of equal-size views is processed) and its one-off cold
cost (first call for a new image size) is reported separately. Wall and CPU (process) seconds
are both given: on a shared machine wall time depends on the other users' load.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
from scipy import ndimage as ndi

from hairlib.preprocess import orientation as O
from hairlib.preprocess.orientation import OrientationConfig, orientation_map, undirected_angle_error


def _time(fn, repeats: int) -> dict:
    walls, cpus = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return {"wall_s": walls, "cpu_s": cpus, "wall_median_s": statistics.median(walls),
            "wall_min_s": min(walls), "cpu_median_s": statistics.median(cpus)}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=512, help="image width = height, pixels")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-direct", action="store_true", help="time the fft method only")
    ap.add_argument("--json", type=Path, default=None, help="write the timings and machine info here")
    args = ap.parse_args(argv)
    if args.size < 16 or args.repeats < 1:
        ap.error("--size must be >= 16 and --repeats >= 1")

    rng = np.random.default_rng(0)
    g = ndi.gaussian_filter(rng.random((args.size, args.size)), 1.2)
    g = ((g - g.min()) / (g.max() - g.min()) * 255).astype(np.uint8)
    image = np.repeat(g[:, :, None], 3, axis=2)
    fft_cfg, direct_cfg = OrientationConfig(method="fft"), OrientationConfig(method="direct")

    O._spectra.cache_clear()
    w0 = time.perf_counter()
    fft_map = orientation_map(image, fft_cfg)
    cold = time.perf_counter() - w0
    res: dict = {"size": args.size, "repeats": args.repeats, "fft_cold_first_call_s": cold,
                 "fft": _time(lambda: orientation_map(image, fft_cfg), args.repeats)}
    print(f"{args.size}x{args.size}, 180 kernels: fft  wall median {res['fft']['wall_median_s']:.3f} s "
          f"(min {res['fft']['wall_min_s']:.3f}, cpu {res['fft']['cpu_median_s']:.3f}); first call {cold:.3f} s")
    if not args.skip_direct:
        res["direct"] = _time(lambda: orientation_map(image, direct_cfg), args.repeats)
        direct_map = orientation_map(image, direct_cfg)
        err = np.degrees(undirected_angle_error(fft_map.angle, direct_map.angle))
        res["fft_vs_direct_same_angle_fraction"] = float((err < 1e-3).mean())
        res["fft_vs_direct_within_1bin_fraction"] = float((err < 1.0 + 1e-3).mean())
        res["speedup_wall"] = res["direct"]["wall_median_s"] / res["fft"]["wall_median_s"]
        print(f"{args.size}x{args.size}, 180 kernels: direct wall median {res['direct']['wall_median_s']:.3f} s "
              f"(cpu {res['direct']['cpu_median_s']:.3f}); fft speed-up x{res['speedup_wall']:.1f}; "
              f"same angle {res['fft_vs_direct_same_angle_fraction']:.4f}")
    res["machine"] = {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
                      "load_avg_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
                      "workers": O._WORKERS}
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    main()
