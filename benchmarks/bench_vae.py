"""Strand VAE training speed: iterations per second at the test / preview / paper model sizes.

    python benchmarks/bench_vae.py --steps 5 --json results/bench_vae.json [--device auto] [--profiles test preview]
        [--max-seconds 30]

Each profile builds its model, batch size, optimiser and loss (``torch.compile``d where the
profile sets ``compile``) as training does, runs one warm-up step (timed apart: it holds the
compile) and then ``--steps`` timed Adam steps (loss with all terms) on synthetic helix strands.
Reports wall it/s and CPU seconds per step (the CPU is often shared), plus the machine and the
share of its CPU time the hypervisor stole during the benchmark (``/proc/stat``).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

from hairlib.device import resolve_device
from dataclasses import asdict

from hairlib.prior.config import VAE_PROFILES
from hairlib.prior.train_vae import make_loss, make_optimizer
from hairlib.prior.training import StealMeter
from hairlib.prior.vae import StrandVAE

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, timed_calls, write_json  # noqa: E402


def _batch(n: int, rng: np.random.Generator) -> torch.Tensor:
    s = np.linspace(0, 1, 100)[None, :]
    r, f, ln = rng.uniform(0.0, 0.006, (n, 1)), rng.uniform(1, 10, (n, 1)), rng.uniform(0.05, 0.45, (n, 1))
    pts = np.stack([r * np.cos(2 * np.pi * f * s) - r, r * np.sin(2 * np.pi * f * s), ln * s], -1)
    return torch.from_numpy(pts.astype(np.float32))


def bench_profile(profile: str, steps: int, device: torch.device, max_seconds: float | None = None) -> dict:
    """Time ``steps`` training steps of the ``profile`` model at its batch size (fewer, at least one,
    where ``max_seconds`` of timed steps run out first: the ``paper`` model on a CPU)."""
    cfg = VAE_PROFILES[profile]
    torch.manual_seed(0)
    model = StrandVAE(asdict(cfg.model)).to(device).train()
    opt = make_optimizer(model, cfg, device)  # the optimiser and loss (compiled where the profile says)
    loss = make_loss(model, cfg)  # that train_strand_vae uses
    x = _batch(int(cfg.batch), np.random.default_rng(0)).to(device)

    def step() -> float:
        terms = loss(x)
        opt.zero_grad(set_to_none=True)
        terms["total"].backward()
        opt.step()
        return terms["total"].item()

    c0 = time.perf_counter()
    step()  # warm-up (and the torch.compile of the loss where the profile sets compile)
    warm = time.perf_counter() - c0
    if device.type == "cuda":
        torch.cuda.synchronize()
    steps, wall, cpu = timed_calls(step, steps, max_seconds, torch.cuda.synchronize if device.type == "cuda" else None)
    return {"profile": profile, "batch": int(cfg.batch), "params": sum(p.numel() for p in model.parameters()),
            "compile": bool(cfg.compile), "first_step_s": warm,
            "steps": steps, "it_per_s": steps / wall, "wall_s_per_it": wall / steps, "cpu_s_per_it": cpu / steps,
            "profile_steps": int(cfg.steps), "est_train_wall_s": wall / steps * int(cfg.steps)}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--max-seconds", type=float, default=None, help="stop a profile's timed steps after this long")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--profiles", nargs="+", default=["test", "preview", "paper"], choices=sorted(VAE_PROFILES))
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    steal = StealMeter()
    rows = [bench_profile(p, args.steps, device, args.max_seconds) for p in args.profiles]
    stolen = steal.share()
    for r in rows:
        print(f"{r['profile']:8s} batch {r['batch']:4d} params {r['params']:>9,d}: {r['it_per_s']:.2f} it/s "
              f"({r['cpu_s_per_it']:.2f} CPU s/it; {r['profile_steps']} steps ~ {r['est_train_wall_s'] / 60:.1f} min; "
              f"first step {r['first_step_s']:.1f} s{', compiled' if r['compile'] else ''})")
    gpu = torch.cuda.get_device_name(0) if device.type == "cuda" else None
    out = {"benchmark": "strand_vae", "device": str(device), "threads": torch.get_num_threads(),
           "machine": machine_info(processor=platform.processor(), torch=torch.__version__, gpu=gpu,
                                   cpu_steal_share=stolen),
           "results": rows}
    write_json(args.json, out)
    return out


if __name__ == "__main__":
    main()
