"""Realism of diffusion-prior samples against the training hairstyles, per sampler setting (issue #16).

    .venv/bin/python benchmarks/bench_prior_realism.py --prior-dir results/prior --samples 8 \
        --json benchmarks/reports/prior_realism.json --md benchmarks/reports/prior_realism.md

Target (issue #16, "Diffusion-prior samples are realistic enough to help"): mean strand length and
mean curvature of sampled hairstyles within 25 % of the training set's, and the share of strand
points inside the bust under 1 %, measured as the prior's realism report does
(``hairlib.prior.train_diffusion.evaluate_diffusion``: 1024 strands per hairstyle rooted at random
on-scalp texels, ``hairlib.prior.realism``: points 1..L-1 against ``BustCollider`` on the template
head, the roots left out; reference = every decoded training texture).

Settings compared (the trained denoiser D is the same in every row):

* ``steps=N churn=S``: EDM's Heun sampler with N steps, stochastic churn S (Karras et al. 2022, Alg. 2);
* ``clip=q``: the same, with every denoised estimate D(x, sigma) clamped per channel to the
  [q, 1 - q] quantiles of the training latents on the scalp (static thresholding, Saharia et al.
  2022): a sample cannot leave the range of codes the VAE decoder was trained on;
* ``temp=t``: the initial noise scaled by t (< 1: a lower-temperature draw).

Also reported: the mean on-scalp code norm of samples and of training textures, and the wall time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402

def _clamped(model, lo: torch.Tensor, hi: torch.Tensor):
    """Denoiser D'(x, s) = clamp(D(x, s), lo, hi) per channel (lo, hi: (C,) in diffusion units)."""
    def D(x, s):
        return torch.maximum(torch.minimum(model(x, s), hi.view(1, -1, 1, 1).to(x)), lo.view(1, -1, 1, 1).to(x))
    D.latent_scale = float(getattr(model, "latent_scale", 1.0))
    return D


def sample_codes(D, n: int, c: int, *, steps: int, churn: float, temp: float, seed: int) -> torch.Tensor:
    """(n, c, 32, 32) VAE codes from the Heun sampler (diffusion units x latent_scale)."""
    from hairlib.prior.sampler import edm_sampler

    gen = torch.Generator().manual_seed(int(seed))
    z = edm_sampler(D, (n, c, 32, 32), num_steps=steps, S_churn=churn, generator=gen, noise_scale=temp)
    return z * float(getattr(D, "latent_scale", 1.0))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--prior-dir", type=Path, default=Path("results/prior"),
                    help="folder with textures.npz, strand_vae.pt, diffusion.pt (rule diffusion_prior)")
    ap.add_argument("--samples", type=int, default=8, help="hairstyles per setting (the preview report: num_samples)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ref-textures", type=int, default=0, help="training textures decoded as the reference (0: all)")
    ap.add_argument("--settings", nargs="+",
                    default=["steps=18", "steps=40", "steps=18,churn=5", "steps=18,clip=0.01",
                             "steps=18,clip=0.05", "steps=18,temp=0.8", "steps=40,churn=40,clip=0.01"],
                    help="comma-separated key=value (steps, churn, clip, temp) per setting")
    ap.add_argument("--json", type=Path, required=True)
    ap.add_argument("--md", type=Path, required=True)
    a = ap.parse_args()
    torch.set_num_threads(2)

    from hairlib.head.template import template_head
    from hairlib.prior.realism import (CURVATURE_TOL, DEEP_DEPTH_M, INSIDE_MAX, LENGTH_TOL, realism_stats,
                                       realism_verdict)
    from hairlib.prior.textures import TextureDataset, texture_to_random_strands
    from hairlib.prior.train_diffusion import load_diffusion, split_textures
    from hairlib.prior.vae import load_strand_vae
    from hairlib.synth.collision import BustCollider

    ds = TextureDataset(a.prior_dir / "textures.npz")
    vae = load_strand_vae(a.prior_dir / "strand_vae.pt")
    model = load_diffusion(a.prior_dir / "diffusion.pt").eval()
    head = template_head()
    collider = BustCollider(head.v_template, head.f)
    train_ids, _held = split_textures(ds)
    rng = np.random.default_rng(a.seed)
    # the reference is every training texture (or --ref-textures of them): 8 random ones gave a curvature
    # mean 2.8x that of another 16, the styles being few and unlike
    n_ref = len(train_ids) if a.ref_textures <= 0 else min(len(train_ids), a.ref_textures)
    ref_ids = train_ids[rng.choice(len(train_ids), n_ref, replace=False)]
    refs, ref_norms = [], []
    for k, t in enumerate(ref_ids):
        Z = ds.texture(t)
        refs.append(texture_to_random_strands(Z, ds.mask, head, None, vae, num_strands=1024,
                                              grid_resolution=ds.resolution, seed=a.seed * 1000 + k))
        Zn = torch.as_tensor(np.asarray(Z, np.float32))
        ref_norms.append(float(Zn.norm(dim=0)[torch.as_tensor(ds.mask)].mean()))
    ref = {**realism_stats(refs, head, collider), "code_norm_mean": float(np.mean(ref_norms))}
    # per-channel quantiles of the training codes on the scalp, in diffusion units
    lat = torch.as_tensor(np.stack([np.asarray(ds.texture(t), np.float32) for t in train_ids[:64]]))
    on = lat.permute(1, 0, 2, 3)[:, :, torch.as_tensor(ds.mask)].reshape(lat.shape[1], -1)
    s = float(getattr(model, "latent_scale", 1.0))
    from hairlib.prior.textures import scalp_grid_full

    m = torch.as_tensor(scalp_grid_full(head, None, 256).mask[4::8, 4::8])  # on-scalp texels of a Z_LR at offset (4, 4)
    rows = []
    for spec in a.settings:
        kv = dict(p.split("=") for p in spec.split(","))
        steps, churn = int(kv.get("steps", 18)), float(kv.get("churn", 0.0))
        clip, temp = float(kv.get("clip", 0.0)), float(kv.get("temp", 1.0))
        D = model
        if clip > 0:
            lo = torch.quantile(on, clip, dim=1) / s
            hi = torch.quantile(on, 1.0 - clip, dim=1) / s
            D = _clamped(model, lo, hi)
        t0 = time.perf_counter()
        with torch.no_grad():
            z = sample_codes(D, a.samples, lat.shape[1], steps=steps, churn=churn, temp=temp, seed=a.seed)
        hs = [texture_to_random_strands(z[k], np.ones(z.shape[-2:], bool), head, None, vae, num_strands=1024,
                                        grid_resolution=256, offset=(4, 4), seed=a.seed * 1000 + k)
              for k in range(a.samples)]
        wall = time.perf_counter() - t0
        st = realism_stats(hs, head, collider)
        norm = float(z.norm(dim=1)[:, m].mean())
        row = {"setting": spec, "steps": steps, "churn": churn, "clip": clip, "temp": temp, **st,
               "code_norm_mean": norm, "wall_s": round(wall, 2), **realism_verdict(st, ref)}
        rows.append(row)
        print(json.dumps(row), flush=True)
    cmd = "python benchmarks/bench_prior_realism.py " + " ".join(sys.argv[1:])
    write_json(a.json, {"command": cmd, "prior_dir": str(a.prior_dir), "samples": a.samples, "seed": a.seed,
                        "targets": {"length_within": LENGTH_TOL, "curvature_within": CURVATURE_TOL, "inside_bust_below": INSIDE_MAX},
                        "reference_training": ref, "rows": rows, "machine": machine_info()})
    md = ["# Diffusion-prior sample realism per sampler setting (issue #16)", "",
          f"Command: `{cmd}`; {a.samples} sampled hairstyles per setting and {len(refs)} decoded training textures, "
          "1024 strands each (the prior's realism report protocol). Target: length and curvature means within 25 % "
          "of the training set's, share of points 1..L-1 inside the bust < 1 % (the root, on the scalp, is left out).", "",
          f"Training reference: length {ref['length_mean_m'] * 1e3:.1f} mm, curvature {ref['curvature_mean']:.4f}, "
          f"points 1..L-1 inside the bust {100 * ref['inside_share']:.2f} % "
          f"(deeper than {DEEP_DEPTH_M * 1e3:g} mm {100 * ref['deep_share']:.2f} %), code norm {ref['code_norm_mean']:.2f}.", "",
          f"| setting | length mm (ratio) | curvature (ratio) | inside bust % | deeper {DEEP_DEPTH_M * 1e3:g} mm % "
          "| code norm | wall s | meets |",
          "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['setting']} | {r['length_mean_m'] * 1e3:.1f} ({r['length_ratio']:.2f}) | {r['curvature_mean']:.4f} "
                  f"({r['curvature_ratio']:.2f}) | {100 * r['inside_share']:.2f} | {100 * r['deep_share']:.2f} | {r['code_norm_mean']:.2f} | "
                  f"{r['wall_s']} | {'yes' if r['meets'] else 'no'} |")
    a.md.parent.mkdir(parents=True, exist_ok=True)
    a.md.write_text("\n".join(md) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
