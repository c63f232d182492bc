"""Time Gabor orientation maps: the "fft" and "direct" methods on the same image, same run.

    python benchmarks/bench_orientation.py --size 512 --repeats 3 --json benchmarks/reports/orientation_speed.json

Target (issue #3, 2-core CPU): 512 x 512 in under 0.5 s (180 kernels, paper settings), compared
in the same run with a straight per-kernel convolution as the official script does it
("direct": one cv2.filter2D per kernel). The image is a fixed random smoothed-noise texture
(RGB uint8). "fft" is timed warm (basis spectra cached, as when a scene folder of equal-size
views is processed); its one-off cold cost (first call for a new image size, torch already
imported) is reported separately, and so is a breakdown of the warm fft call into its stages
(DoG, K basis FFT convolutions, per-pixel reduction). Wall and CPU (process, all threads)
seconds are both given, with the 1/5/15-minute load averages before and after: on a shared
machine wall time depends on the other users' load.
"""

from __future__ import annotations

import argparse
import sys
import os
import platform
import resource
import statistics
import time
from pathlib import Path

import numpy as np
import scipy
import torch  # imported up front so that the "cold" figure is the cache fill, not the import
from scipy import ndimage as ndi

from hairlib.preprocess import orientation as O
from hairlib.preprocess.orientation import OrientationConfig, orientation_map, undirected_angle_error

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import write_json  # noqa: E402

TARGET_S = 0.5


def _time(fn, repeats: int) -> dict:
    walls, cpus = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return {"wall_s": walls, "cpu_s": cpus, "wall_median_s": statistics.median(walls),
            "wall_min_s": min(walls), "cpu_median_s": statistics.median(cpus)}


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _load() -> list[float] | None:
    return [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg") else None


def _stages(image: np.ndarray, cfg: OrientationConfig, repeats: int) -> dict:
    """Warm fft call split into its stages (whole-image path only, i.e. FFT-friendly sizes)."""
    grey = O.preprocess_grey(image, cfg)
    H, W = grey.shape
    U = O._basis(cfg)[0]
    out = {"dog": _time(lambda: O.preprocess_grey(image, cfg), repeats)}
    if O._fast_len(H) != H or O._fast_len(W) != W or U.shape[1] * H * W * 4 > O._STACK_BUDGET:
        return out  # tiled path: the stages interleave per tile
    B = O._responses_fft(grey, cfg, (0, 0), (H, W))
    out["basis_fft"] = _time(lambda: O._responses_fft(grey, cfg, (0, 0), (H, W)), repeats)
    out["reduce"] = _time(lambda: O._reduce(B, U, cfg.num_angles), repeats)
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=512, help="image width (and height unless --height), pixels")
    ap.add_argument("--height", type=int, default=None, help="image height, pixels (default: --size)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-direct", action="store_true", help="time the fft method only")
    ap.add_argument("--json", type=Path, default=None, help="write the timings and machine info here")
    args = ap.parse_args(argv)
    H, W = (args.height or args.size), args.size
    if min(H, W) < 16 or args.repeats < 1:
        ap.error("--size / --height must be >= 16 and --repeats >= 1")

    load_before = _load()
    rng = np.random.default_rng(0)
    g = ndi.gaussian_filter(rng.random((H, W)), 1.2)
    g = ((g - g.min()) / (g.max() - g.min()) * 255).astype(np.uint8)
    image = np.repeat(g[:, :, None], 3, axis=2)
    fft_cfg, direct_cfg = OrientationConfig(method="fft"), OrientationConfig(method="direct")

    O._spectra.cache_clear()
    O._basis.cache_clear()
    w0, c0 = time.perf_counter(), time.process_time()
    fft_map = orientation_map(image, fft_cfg)
    cold, cold_cpu = time.perf_counter() - w0, time.process_time() - c0
    K = int(O._basis(fft_cfg)[0].shape[1])
    res: dict = {"width": W, "height": H, "repeats": args.repeats, "num_angles": fft_cfg.num_angles,
                 "basis_rank_K": K, "target_s": TARGET_S,
                 "fft_cold_first_call_s": cold, "fft_cold_first_call_cpu_s": cold_cpu,
                 "fft": _time(lambda: orientation_map(image, fft_cfg), args.repeats)}
    res["fft_stages"] = _stages(image, fft_cfg, args.repeats)
    f = res["fft"]
    res["fft_target_met_wall"] = f["wall_median_s"] < TARGET_S if (W, H) == (512, 512) else None
    stages = ", ".join(f"{k} {v['wall_median_s']:.3f}" for k, v in res["fft_stages"].items())
    print(f"{W}x{H}, {fft_cfg.num_angles} kernels (basis K = {K}): fft    wall median {f['wall_median_s']:.3f} s "
          f"(min {f['wall_min_s']:.3f}, cpu {f['cpu_median_s']:.3f}); first call {cold:.3f} s; stages: {stages}")
    if not args.skip_direct:
        res["direct"] = _time(lambda: orientation_map(image, direct_cfg), args.repeats)
        direct_map = orientation_map(image, direct_cfg)
        err = np.degrees(undirected_angle_error(fft_map.angle, direct_map.angle))
        same = err < 1e-3
        res["fft_vs_direct_same_angle_fraction"] = float(same.mean())
        res["fft_vs_direct_within_1bin_fraction"] = float((err < 1.0 + 1e-3).mean())
        res["fft_vs_direct_variance_max_abs_diff_same_angle"] = float(
            np.abs(fft_map.variance[same] - direct_map.variance[same]).max())
        res["speedup_wall"] = res["direct"]["wall_median_s"] / f["wall_median_s"]
        res["speedup_cpu"] = res["direct"]["cpu_median_s"] / f["cpu_median_s"]
        d = res["direct"]
        print(f"{W}x{H}, {fft_cfg.num_angles} kernels: direct wall median {d['wall_median_s']:.3f} s "
              f"(cpu {d['cpu_median_s']:.3f}); fft speed-up x{res['speedup_wall']:.1f} wall, "
              f"x{res['speedup_cpu']:.1f} cpu; same angle {res['fft_vs_direct_same_angle_fraction']:.4f}, "
              f"within 1 bin {res['fft_vs_direct_within_1bin_fraction']:.4f}")
    res["machine"] = {"cpus": os.cpu_count(), "cpu_model": _cpu_model(), "platform": platform.platform(),
                      "python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
                      "torch": torch.__version__, "torch_threads": torch.get_num_threads(),
                      "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"), "workers": O._WORKERS,
                      "load_avg_before": load_before, "load_avg_after": _load(),
                      "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}
    if (W, H) == (512, 512):
        verdict = "met" if res["fft_target_met_wall"] else f"NOT met (x{f['wall_median_s'] / TARGET_S:.2f} of it)"
        verdict = f"target {TARGET_S} s wall at 512 x 512: {verdict}"
    else:
        verdict = f"fft {f['wall_median_s'] / (W * H / 1e6):.2f} s per megapixel (the target is for 512 x 512)"
    print(f"{verdict}; load avg (1/5/15 min) before {load_before}, after "
          f"{res['machine']['load_avg_after']} on {os.cpu_count()} cpus ({res['machine']['cpu_model']}); "
          f"peak RSS {res['machine']['peak_rss_mb']:.0f} MB")
    return write_json(args.json, res)


if __name__ == "__main__":
    main()
