"""Stage II benchmark (issue #16): strand-decoder throughput and per-iteration time of each method.

Decoder throughput uses a strand VAE of the profile's architecture (random weights unless --vae:
the time depends on the architecture only). Per-iteration times run the real loss path of
``hairlib.fine.trainer.compute_losses`` + backward + Adam step on a subject folder laid out as the
workflow writes it (scene/, head/, masks/, coarse/, surface/; e.g. an oracle subject).

    .venv/bin/python benchmarks/bench_fine.py --subject results/synth_straight_medium \
        --vae results/prior/strand_vae.pt --diffusion results/prior/diffusion.pt --profile preview \
        --json benchmarks/reports/bench_fine.json
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, timed_calls, write_json  # noqa: E402


def _vae(path: str | None, profile: str):
    from hairlib.prior.vae import StrandVAE, load_strand_vae

    if path:
        return load_strand_vae(path, "cpu")
    try:
        from hairlib.prior.config import VAE_PROFILES  # the lead's move of the profile tables
    except ImportError:
        from hairlib.prior.train_vae import VAE_PROFILES
    import dataclasses

    p = VAE_PROFILES[profile]
    model = p["model"] if isinstance(p, dict) else p.model
    model = dataclasses.asdict(model) if dataclasses.is_dataclass(model) else dict(model)
    return StrandVAE({k: (list(v) if isinstance(v, tuple) else v) for k, v in model.items()}).eval()


def decoder_throughput(vae, batches=(1900, 10000), steps: int = 5) -> dict:
    out = {}
    for b in batches:
        z = torch.randn(b, vae.latent_dim)
        with torch.no_grad():
            n, wall, _ = timed_calls(lambda: vae.decode(z), steps, max_seconds=30)
        out[f"decode_{b}_strands_per_s"] = round(n * b / wall, 1)
        zz = z.clone().requires_grad_(True)
        n, wall, _ = timed_calls(lambda: vae.decode(zz).sum().backward(), steps, max_seconds=30)
        out[f"decode_backward_{b}_strands_per_s"] = round(n * b / wall, 1)
    return out


def iteration_times(subject: Path, vae, diffusion: str | None, profile: str, methods: list[str], iters: int,
                    overrides: dict | None = None) -> dict:
    from hairlib.coarse.grids import load_grid
    from hairlib.fine.config import PROFILES, method_config
    from hairlib.fine.decode import load_fitted_head
    from hairlib.fine.trainer import FineModel, _weights, compute_losses
    from hairlib.geometry.rays import bounding_sphere
    from hairlib.head import scene_to_metres
    from hairlib.io.scene import load_scene
    from hairlib.pipeline.fine import build_inputs
    from hairlib.stage_config import override

    scene = load_scene(subject / "scene")
    f = scene_to_metres(subject / "head")
    unit = float(bounding_sphere(scene.scale_mat)[1]) * f
    head, verts = load_fitted_head(subject / "head")
    f_hair = load_grid(subject / "coarse" / "hair_sdf.npz")
    if diffusion:
        from hairlib.prior.train_diffusion import load_diffusion

        D = load_diffusion(diffusion, "cpu")
    else:  # random weights of the profile's denoiser (the time depends on the architecture only)
        from hairlib.prior.train_diffusion import build_model, resolve_profile

        D = build_model(resolve_profile(profile), 0.5, vae.latent_dim, 1.0).eval()
    out = {}
    for m in methods:
        cfg = method_config(override(PROFILES[profile], overrides or {}, "fine"), m)
        inputs, dec = build_inputs(scene, subject / "coarse", subject / "surface", subject / "masks", head, verts,
                                   f_hair, vae, cfg, f, unit, "cpu")
        model = FineModel(cfg, inputs.render_modules)
        opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
        gen = torch.Generator().manual_seed(0)
        w = _weights(cfg)
        state = {"step": 0}

        def step():
            terms, _ = compute_losses(state["step"], model, dec, inputs, cfg, D, gen)
            total = sum(w[k] * v for k, v in terms.items())
            opt.zero_grad()
            total.backward()
            opt.step()
            state["step"] += 1

        step()  # warm-up
        n, wall, cpu = timed_calls(step, iters, max_seconds=120)
        out[m] = {"seconds_per_iteration": round(wall / n, 3), "cpu_seconds_per_iteration": round(cpu / n, 3),
                  "iterations_timed": n, "projected_training_minutes": round(wall / n * cfg.iterations / 60, 1)}
        print(m, out[m], flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--profile", default="preview", choices=["test", "preview", "paper"])
    ap.add_argument("--subject", type=Path, help="subject folder (scene, head, masks, coarse, surface)")
    ap.add_argument("--vae", help="strand_vae.pt (default: random weights of the profile's architecture)")
    ap.add_argument("--diffusion", help="diffusion.pt (default: random weights of the profile's architecture)")
    ap.add_argument("--methods", default="geom,mask,rgb,render_ns,fine_no_prior,fine")
    ap.add_argument("--iters", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--prior-samples", type=int, default=None, help="replace fine.prior_samples of the profile")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    t0 = time.perf_counter()
    m = torch.randn(2048, 2048)
    n, wall, _ = timed_calls(lambda: m @ m, 3)
    matmul_s = wall / n  # the machine's speed now (FINDINGS: 0.13 s on an idle 2-core host)
    vae = _vae(a.vae, a.profile)
    rep = {"machine": machine_info(torch=torch.__version__, threads=a.threads, matmul_2048_s=round(matmul_s, 3)),
           "profile": a.profile,
           "vae": a.vae or "random weights, profile architecture",
           "diffusion": a.diffusion or "random weights, profile architecture", "decoder": decoder_throughput(vae)}
    print("decoder", rep["decoder"], flush=True)
    if a.subject:
        ov = {} if a.prior_samples is None else {"prior_samples": a.prior_samples}
        rep["overrides"] = ov
        rep["iteration"] = iteration_times(a.subject, vae, a.diffusion, a.profile, a.methods.split(","), a.iters, ov)
    rep["machine"]["load_avg_1min_end"] = machine_info()["load_avg_1min"]
    rep["seconds"] = round(time.perf_counter() - t0, 1)
    write_json(a.json, rep)


if __name__ == "__main__":
    main()
