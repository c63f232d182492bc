"""Stage II benchmark (issue #16): strand-decoder throughput and per-iteration time of each method.

Decoder throughput uses a strand VAE of the profile's architecture (random weights unless --vae:
the time depends on the architecture only). Per-iteration times run the real loss path of
``hairlib.fine.trainer.compute_losses`` + backward + Adam step on a subject folder laid out as the
workflow writes it (scene/, head/, masks/, coarse/, surface/; e.g. an oracle subject).

    .venv/bin/python benchmarks/bench_fine.py --subject results/synth_straight_medium \
        --vae results/prior/strand_vae.pt --diffusion results/prior/diffusion.pt --profile preview \
        --json benchmarks/reports/bench_fine.json
    # L_prior's share of an iteration: fine.prior_samples 8 against 32, interleaved rounds in one process
    .venv/bin/python benchmarks/bench_fine.py --subject ... --methods none --compare-prior-samples 8 32 --iters 5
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



class _Subject:
    """A subject folder's Stage II inputs and the priors, loaded once; :meth:`stepper` gives one training
    step (losses of ``compute_losses`` + backward + Adam) of a config."""

    def __init__(self, subject: Path, vae, diffusion: str | None, profile: str) -> None:
        from hairlib.coarse.grids import load_grid
        from hairlib.fine.decode import load_fitted_head
        from hairlib.geometry.rays import bounding_sphere
        from hairlib.head import scene_to_metres
        from hairlib.io.scene import load_scene

        self.subject, self.vae = subject, vae
        self.scene = load_scene(subject / "scene")
        self.f = scene_to_metres(subject / "head")
        self.unit = float(bounding_sphere(self.scene.scale_mat)[1]) * self.f
        self.head, self.verts = load_fitted_head(subject / "head")
        self.f_hair = load_grid(subject / "coarse" / "hair_sdf.npz")
        if diffusion:
            from hairlib.prior.train_diffusion import load_diffusion

            self.D = load_diffusion(diffusion, "cpu")
        else:  # random weights of the profile's denoiser (the time depends on the architecture only)
            from hairlib.prior.train_diffusion import build_model, resolve_profile

            self.D = build_model(resolve_profile(profile), 0.5, vae.latent_dim, 1.0).eval()

    def inputs(self, cfg):
        """(FineInputs, StrandDecoder) of ``cfg``, as rule ``fine`` builds them."""
        from hairlib.pipeline.fine import build_inputs

        s = self.subject
        return build_inputs(self.scene, s / "coarse", s / "surface", s / "masks", self.head, self.verts,
                            self.f_hair, self.vae, cfg, self.f, self.unit, "cpu")

    def stepper(self, cfg):
        """(step, state): ``step()`` runs one iteration with ``state["cfg"]`` (replaceable between calls)."""
        from hairlib.fine.trainer import FineModel, _weights, compute_losses

        inputs, dec = self.inputs(cfg)
        model = FineModel(cfg, inputs.render_modules)
        opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
        gen = torch.Generator().manual_seed(0)
        w = _weights(cfg)
        state = {"step": 0, "cfg": cfg}

        def step():
            terms, _ = compute_losses(state["step"], model, dec, inputs, state["cfg"], self.D, gen)
            total = sum(w[k] * v for k, v in terms.items())
            opt.zero_grad()
            total.backward()
            opt.step()
            state["step"] += 1

        return step, state


def iteration_times(subject: Path, vae, diffusion: str | None, profile: str, methods: list[str], iters: int,
                    overrides: dict | None = None) -> dict:
    from hairlib.fine.config import PROFILES, method_config
    from hairlib.stage_config import override

    subj = _Subject(subject, vae, diffusion, profile)
    out = {}
    for m in methods:
        cfg = method_config(override(PROFILES[profile], overrides or {}, "fine"), m)
        step, _ = subj.stepper(cfg)
        step()  # warm-up
        n, wall, cpu = timed_calls(step, iters, max_seconds=120)
        out[m] = {"seconds_per_iteration": round(wall / n, 3), "cpu_seconds_per_iteration": round(cpu / n, 3),
                  "iterations_timed": n, "projected_training_minutes": round(wall / n * cfg.iterations / 60, 1)}
        print(m, out[m], flush=True)
    return out


def term_times(subject: Path, vae, diffusion: str | None, profile: str, iters: int) -> dict:
    """Mean seconds of each part of a ``fine`` iteration (forward of each loss term, then one backward
    of the weighted sum), over ``iters`` iterations after one warm-up."""
    from hairlib.fine import losses as FL
    from hairlib.fine.config import PROFILES, method_config
    from hairlib.fine.decode import even_root_indices
    from hairlib.fine.texture import sample_texture
    from hairlib.fine.trainer import FineModel, _weights

    subj = _Subject(subject, vae, diffusion, profile)
    cfg = method_config(PROFILES[profile], "fine")
    inputs, dec = subj.inputs(cfg)
    model = FineModel(cfg, inputs.render_modules)
    gen = torch.Generator().manual_seed(0)
    w = _weights(cfg)
    sums: dict[str, float] = {}
    for it in range(iters + 1):
        t: dict[str, float] = {}
        terms: dict[str, torch.Tensor] = {}

        def timed(name, fn):
            t0 = time.perf_counter()
            r = fn()
            t[name] = time.perf_counter() - t0
            return r

        Zg, Za = timed("texture_unet", model.textures)
        idx = even_root_indices(inputs.roots, cfg.strands_per_iter, gen)
        strands, _ = timed("decode", lambda: dec(Zg, idx))
        terms["vol"] = timed("vol", lambda: FL.loss_vol(strands, inputs.f_hair, inputs.unit))
        K = min(cfg.chamfer_points, len(inputs.surface_points))
        pick = torch.randperm(len(inputs.surface_points), generator=gen)[:K]
        terms["chm"] = timed("chm", lambda: FL.loss_chamfer(inputs.surface_points[pick], strands, inputs.unit))
        terms["orient"] = timed("orient", lambda: FL.loss_orient(strands, inputs.f_hair, inputs.surface_index,
                                                                 inputs.unit, cfg.orient_threshold)[0])
        terms["prior"] = timed("prior", lambda: FL.loss_prior(subj.D, Zg, inputs.scalp_mask, cfg.prior_samples, gen))
        z_app = sample_texture(Za, inputs.roots.subset(idx).uv.to(Za.dtype))
        rt = timed("render", lambda: inputs.render_loss(it, strands, z_app))
        terms["silhouette"], terms["rgb"] = rt["silhouette"], rt["rgb"]
        timed("backward", lambda: sum(w[k] * v for k, v in terms.items()).backward())
        if it:  # the first iteration is the warm-up
            for k, v in t.items():
                sums[k] = sums.get(k, 0.0) + v
    out = {k: round(v / iters, 3) for k, v in sums.items()}
    out["total"] = round(sum(sums.values()) / iters, 3)
    print("terms", out, flush=True)
    return out


def prior_samples_rounds(subject: Path, vae, diffusion: str | None, profile: str, counts: list[int], iters: int,
                         rounds: int = 2) -> dict:
    """Seconds per ``fine`` iteration with each ``fine.prior_samples`` of ``counts``, timed in interleaved
    rounds on one model in one process (so the host's drift between processes does not enter the
    comparison)."""
    import dataclasses

    from hairlib.fine.config import PROFILES, method_config

    base = method_config(PROFILES[profile], "fine")
    step, state = _Subject(subject, vae, diffusion, profile).stepper(base)
    step()  # warm-up
    out: dict[str, list[float]] = {str(c): [] for c in counts}
    for _ in range(rounds):
        for c in counts:
            state["cfg"] = dataclasses.replace(base, prior_samples=int(c))
            n, wall, _ = timed_calls(step, iters, max_seconds=120)
            out[str(c)].append(round(wall / n, 3))
            print(f"prior_samples {c}: {wall / n:.3f} s/it", flush=True)
    return {"seconds_per_iteration_by_round": out, "iterations_per_round": iters}


def compile_rounds(subject: Path, vae, diffusion: str | None, profile: str, iters: int, rounds: int = 2) -> dict:
    """Seconds per ``fine`` iteration with ``fine.compile_decoder`` off and on, in interleaved rounds in
    one process (two models; each warmed up first, the compiled one's warm-up holds the compile)."""
    import dataclasses

    from hairlib.fine.config import PROFILES, method_config

    base = method_config(PROFILES[profile], "fine")
    sub = _Subject(subject, vae, diffusion, profile)
    steppers, warm = {}, {}
    for flag in (False, True):
        step, _ = sub.stepper(dataclasses.replace(base, compile_decoder=flag))
        t = time.perf_counter()
        step()
        warm[str(flag)] = round(time.perf_counter() - t, 2)
        steppers[str(flag)] = step
    out: dict[str, list[float]] = {k: [] for k in steppers}
    for _ in range(rounds):
        for k, step in steppers.items():
            n, wall, _ = timed_calls(step, iters, max_seconds=120)
            out[k].append(round(wall / n, 3))
            print(f"compile_decoder {k}: {wall / n:.3f} s/it", flush=True)
    return {"seconds_per_iteration_by_round": out, "warmup_seconds": warm, "iterations_per_round": iters}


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
    ap.add_argument("--terms", action="store_true", help="time each part of a fine iteration")
    ap.add_argument("--compare-prior-samples", type=int, nargs="+", default=None,
                    help="time method fine with each of these fine.prior_samples in interleaved rounds")
    ap.add_argument("--compare-compile", action="store_true",
                    help="time method fine with fine.compile_decoder off and on in interleaved rounds")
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
        methods = [m for m in a.methods.split(",") if m and m != "none"]
        if methods:
            rep["iteration"] = iteration_times(a.subject, vae, a.diffusion, a.profile, methods, a.iters, ov)
    if a.subject and a.terms:
        rep["terms_seconds"] = term_times(a.subject, vae, a.diffusion, a.profile, a.iters)
    if a.subject and a.compare_prior_samples:
        rep["prior_samples_rounds"] = prior_samples_rounds(a.subject, vae, a.diffusion, a.profile,
                                                           a.compare_prior_samples, a.iters)
    if a.subject and a.compare_compile:
        rep["compile_rounds"] = compile_rounds(a.subject, vae, a.diffusion, a.profile, a.iters)
    rep["machine"]["load_avg_1min_end"] = machine_info()["load_avg_1min"]
    rep["seconds"] = round(time.perf_counter() - t0, 1)
    write_json(a.json, rep)


if __name__ == "__main__":
    main()
