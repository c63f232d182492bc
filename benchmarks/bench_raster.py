"""Soft hair rasteriser speed and memory: forward + backward of ``render_strands`` (ribbons, K = 16,
blur 1e-4, sigma = gamma = 1e-5, 16 appearance channels, a sphere bust as occluder) with 2,000
strands x 100 points at 128, 256 and 512 px, per device, plus the issue's memory target
(1,900 strands at 512 px within 8 GB).

    python benchmarks/bench_raster.py --json benchmarks/reports/bench_raster.json [--device auto]
        [--sizes 128 256 512] [--strands 2000] [--steps 3] [--threads 1]

Each case runs in a fresh interpreter so that its peak memory is its own: CPU peak = growth of the
process's maximum resident set over the case (after imports and scene building); CUDA peak =
``torch.cuda.max_memory_allocated``. Timings: one warm-up call (it holds the compile with --compiled yes), then the median of ``--steps``
timed calls; wall and CPU seconds of the process (the CPU here is shared by several engineers: the
load average is recorded beside each case). The scene: roots on the upper 60 % of a 0.1 m sphere,
strands 0.25 m long falling outward and down with a small wave, camera 0.6 m away, focal 1.1 x size.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402

HALF_WIDTH = 0.0005  # m, the official ribbon half width


def head_scene(n_strands: int, n_points: int, size: int, device, seed: int = 0):
    """Synthetic strands (N, L, 3) metres, a one-view CameraBatch and a sphere bust (verts, faces)."""
    from hairlib.geometry.cameras import CameraBatch

    g = torch.Generator().manual_seed(seed)
    u = torch.rand(n_strands, generator=g)
    ph = torch.rand(n_strands, generator=g) * 2 * math.pi
    th = torch.acos(1 - 1.2 * u)
    n = torch.stack([torch.sin(th) * torch.cos(ph), -torch.cos(th), torch.sin(th) * torch.sin(ph)], -1)
    s = torch.linspace(0, 1, n_points)[None, :, None]
    d0 = n + 0.3 * torch.randn(n_strands, 3, generator=g)
    down = torch.tensor([0.0, 1.0, 0.0])
    pts = 0.1 * n[:, None] + 0.25 * s * (0.5 * d0[:, None] + 1.5 * s * down) / 1.5
    pts = pts + 0.01 * torch.sin(20 * s + torch.rand(n_strands, 1, 1, generator=g) * 6) * n[:, None]
    f = 1.1 * size
    K = torch.tensor([[[f, 0, (size - 1) / 2], [0, f, (size - 1) / 2], [0, 0, 1.0]]])
    cam = CameraBatch(K, torch.eye(3)[None], torch.tensor([[0.0, -0.05, 0.6]]), torch.tensor([size]),
                      torch.tensor([size])).to(device)
    m = 32
    T, P = torch.meshgrid(torch.linspace(0, math.pi, m), torch.linspace(0, 2 * math.pi, 2 * m), indexing="ij")
    sv = 0.095 * torch.stack([torch.sin(T) * torch.cos(P), torch.cos(T), torch.sin(T) * torch.sin(P)], -1).reshape(-1, 3)
    i = torch.arange(m - 1)[:, None] * (2 * m) + torch.arange(2 * m - 1)[None]
    sf = torch.cat([torch.stack([i, i + 1, i + 2 * m + 1], -1).reshape(-1, 3),
                    torch.stack([i, i + 2 * m + 1, i + 2 * m], -1).reshape(-1, 3)])
    return pts.to(device), cam, (sv.to(device), sf.to(device))


def run_case(size: int, n_strands: int, steps: int, device_spec: str, threads: int, compiled: bool = False) -> dict:
    """One case in this interpreter: warm-up, ``steps`` timed forward + backward calls."""
    import resource

    from hairlib.device import resolve_device
    from hairlib.render import render_strands

    torch.set_num_threads(threads)
    device = resolve_device(device_spec)
    pts, cam, bust = head_scene(n_strands, 100, size, device)
    pts.requires_grad_(True)
    app = torch.rand(n_strands, 16, device=device, requires_grad=True)
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
        base = torch.cuda.memory_allocated(device)

    def call():
        sync()
        t0, c0 = time.perf_counter(), time.process_time()
        out = render_strands(pts, cam, (size, size), HALF_WIDTH, app, occluder=bust, compiled=compiled)
        loss = out.silhouette.mean() + out.features.mean()
        sync()
        t1 = time.perf_counter()
        loss.backward()
        sync()
        t2, c2 = time.perf_counter(), time.process_time()
        pts.grad = None
        app.grad = None
        cover = float((out.face_idx[..., 0] >= 0).float().mean())
        full = float((out.face_idx[..., -1] >= 0).float().mean())
        return t1 - t0, t2 - t1, c2 - c0, cover, full

    t0 = time.perf_counter()
    call()  # warm-up (holds the compile when compiled)
    warmup_s = time.perf_counter() - t0
    runs = [call() for _ in range(steps)]
    med = lambda xs: sorted(xs)[len(xs) // 2]  # noqa: E731
    if device.type == "cuda":
        peak_mb = (torch.cuda.max_memory_allocated(device) - base) / 2 ** 20
    else:
        peak_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024.0
    return {"size": size, "strands": n_strands, "points": 100, "faces": 2 * n_strands * 99, "device": str(device),
            "threads": threads, "compiled": compiled, "warmup_s": warmup_s, "steps": steps, "forward_s": med([r[0] for r in runs]),
            "backward_s": med([r[1] for r in runs]), "total_s": med([r[0] + r[1] for r in runs]),
            "cpu_s_per_call": med([r[2] for r in runs]), "all_total_s": [r[0] + r[1] for r in runs],
            "covered_px_share": runs[0][3], "full_k_px_share": runs[0][4], "peak_memory_mb": peak_mb,
            "peak_memory_kind": "cuda max_memory_allocated" if device.type == "cuda" else "CPU max RSS growth",
            "load_avg_1min_after": os.getloadavg()[0]}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--device", default="auto", help="auto, cpu, cuda, ...; 'all': cpu and cuda when present")
    ap.add_argument("--sizes", type=int, nargs="+", default=[128, 256, 512])
    ap.add_argument("--strands", type=int, default=2000)
    ap.add_argument("--memory-strands", type=int, default=1900, help="the 8 GB target case at 512 px")
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--compiled", choices=["no", "yes", "both"], default="both",
                    help="per-slot geometry through torch.compile (soft_rasterize(compiled=True))")
    ap.add_argument("--case", nargs=3, metavar=("SIZE", "STRANDS", "DEVICE"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.case:
        print(json.dumps(run_case(int(a.case[0]), int(a.case[1]), a.steps, a.case[2], a.threads,
                                  a.compiled == "yes")))
        return {}
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else []) if a.device == "all" else [a.device]
    cases = [(s, a.strands) for s in a.sizes] + [(512, a.memory_strands)]
    results = []
    modes = {"no": ["no"], "yes": ["yes"], "both": ["no", "yes"]}[a.compiled]
    for dev, mode, (size, n) in ((d, m, c) for d in devices for m in modes for c in cases):
        load = os.getloadavg()[0]
        cmd = [sys.executable, __file__, "--case", str(size), str(n), dev, "--steps", str(a.steps),
               "--threads", str(a.threads), "--compiled", mode]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"bench_raster case {size} px, {n} strands on {dev} failed:\n{res.stderr}")
        r = json.loads(res.stdout.strip().splitlines()[-1])
        r["load_avg_1min_before"] = load
        if n == a.memory_strands and size == 512:
            r["target"] = "1900 strands at 512 px within 8 GB"
            r["within_8gb"] = r["peak_memory_mb"] < 8192
        results.append(r)
        print(f"{dev} compiled={mode} {size:4d} px {n} strands: fwd {r['forward_s']:.2f} s bwd {r['backward_s']:.2f} s "
              f"(cpu {r['cpu_s_per_call']:.2f} s, warm-up {r['warmup_s']:.1f} s) peak {r['peak_memory_mb']:.0f} MB load {load:.1f}", flush=True)
    report = {"benchmark": "bench_raster", "command": "python benchmarks/bench_raster.py " + " ".join(argv or sys.argv[1:]),
              "machine": machine_info(torch=torch.__version__, cuda=torch.cuda.is_available()),
              "settings": {"faces_per_pixel": 16, "blur_radius": 1e-4, "sigma": 1e-5, "gamma": 1e-5,
                           "half_width_m": HALF_WIDTH, "features": 16, "occluder": "sphere r=0.095 m, 3968 faces"},
              "results": results}
    return write_json(a.json, report)


if __name__ == "__main__":
    main()
