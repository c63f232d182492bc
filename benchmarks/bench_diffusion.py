"""Training and sampling speed of the diffusion prior's U-Net per profile size.

    python benchmarks/bench_diffusion.py --profiles test preview --steps 5 --threads 2 --json results/bench_diffusion.json
        [--max-seconds 60 --warmup 1]  # the paper size on a CPU

Times AdamW training steps (EDM loss on random (B, 64, 32, 32) Z_LR) and denoiser evaluations
(one Heun sampler step = 2 of them) at each profile's U-Net size and batch size; writes the
iterations per second and machine info as JSON. The ``paper`` size is meant for a GPU.
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

import torch

from hairlib.device import resolve_device
from hairlib.prior.edm import EDMLoss
from hairlib.prior.train_diffusion import DIFFUSION_PROFILES, build_model, resolve_profile

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, timed_calls, write_json  # noqa: E402


def bench(profile: str, steps: int, device: torch.device, batch: int | None, max_seconds: float | None = None,
          warmup: int = 2) -> dict:
    """Time training steps and denoiser evaluations of the ``profile`` U-Net at its batch size: ``warmup``
    untimed steps, then ``steps`` timed ones (fewer, at least one, once ``max_seconds`` have run)."""
    cfg = resolve_profile(profile)
    bsz = int(batch or cfg["batch_size"])
    model = build_model(cfg, 0.5, 64).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    loss_fn = EDMLoss(0.5)
    y = torch.randn(bsz, 64, 32, 32, device=device)
    mask = torch.ones(32, 32, dtype=torch.bool, device=device)

    def sync():
        if device.type == "cuda":
            torch.cuda.synchronize()

    def train_step() -> None:
        loss = loss_fn(model, y, mask)
        opt.zero_grad()
        loss.backward()
        opt.step()

    def timed(fn) -> tuple[float, float]:  # (wall s, CPU s) per call
        n, wall, cpu = timed_calls(fn, steps, max_seconds, sync)
        return wall / n, cpu / n

    for _ in range(warmup):
        train_step()
    sync()
    train_s, train_cpu = timed(train_step)
    model.eval()
    with torch.no_grad():
        eval_s, _ = timed(lambda: model(y, torch.full((bsz,), 1.0, device=device)))
    return {"profile": profile, "params": sum(p.numel() for p in model.parameters()), "batch_size": bsz,
            "train_it_per_s": 1.0 / train_s, "train_s_per_it": train_s, "train_cpu_s_per_it": train_cpu,
            "denoiser_evals_per_s": 1.0 / eval_s, "profile_steps": cfg["steps"],
            "est_train_minutes": cfg["steps"] * train_s / 60.0}


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--profiles", nargs="+", default=["test", "preview"], choices=sorted(DIFFUSION_PROFILES))
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--batch", type=int, default=None, help="override the profile's batch size")
    ap.add_argument("--max-seconds", type=float, default=None, help="stop a profile's timed steps after this long")
    ap.add_argument("--warmup", type=int, default=2, help="untimed training steps first")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    rows = [bench(p, args.steps, device, args.batch, args.max_seconds, args.warmup) for p in args.profiles]
    for r in rows:
        print(f"{r['profile']:8s} {r['params'] / 1e6:7.2f} M params, batch {r['batch_size']:3d}: "
              f"{r['train_it_per_s']:7.3f} train it/s ({r['train_cpu_s_per_it']:.2f} CPU s/it), "
              f"{r['denoiser_evals_per_s']:7.2f} denoiser evals/s; {r['profile_steps']} steps ~ "
              f"{r['est_train_minutes']:.1f} min")
    gpu = torch.cuda.get_device_name(0) if device.type == "cuda" else None
    info = machine_info(machine=platform.machine(), processor=platform.processor(), threads=args.threads,
                        torch=torch.__version__, device=str(device), gpu=gpu)
    write_json(args.json, {"machine": info, "results": rows})
    return rows


if __name__ == "__main__":
    main()
