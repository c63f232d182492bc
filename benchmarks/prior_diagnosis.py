"""Why diffusion-prior samples miss the realism targets: texture roughness and the denoiser per sigma (issue #16).

    .venv/bin/python benchmarks/prior_diagnosis.py --prior-dir results/prior --json OUT.json

Figures, all on Z_LR at offset (4, 4) (the sampler's), on-scalp texels only:

* ``roughness``: mean over horizontally adjacent on-scalp texel pairs of ||z(q, r+1) - z(q, r)||^2
  (summed over the 64 code channels, VAE code units), for the training textures and for ``--samples``
  Heun samples (18 steps). Neighbouring strands of a hairstyle are alike, so training textures are smooth.
* ``denoiser``: for 8 training Z_LR, noised at each sigma (diffusion units), the per-element MSE of the
  noisy input and of D's output against the clean texture, and the roughness of D's output. A denoiser
  that has learned p_data has an MSE that grows with sigma.
* ``pca``: samples projected onto the top k principal components of the training codes (the rest set to
  the mean), with the realism figures of ``hairlib.prior.realism`` (does the roughness in the minor
  components cause the excess curvature and penetration?), and the mean point error of decoding
  training textures so projected.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402
from bench_prior_realism import sample_codes  # noqa: E402


def roughness(x: np.ndarray, mask: np.ndarray) -> float:
    """Mean squared difference of horizontally adjacent on-scalp texels, summed over channels: x (B, C, r, r)."""
    k = (mask[..., 1:] & mask[..., :-1])[None, None]
    return float((((x[..., 1:] - x[..., :-1]) ** 2) * k).sum() / (k.sum() * x.shape[0]))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--prior-dir", type=Path, default=Path("results/prior"))
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, required=True)
    a = ap.parse_args()
    torch.set_num_threads(1)

    from hairlib.head.template import template_head
    from hairlib.prior.realism import realism_stats, realism_verdict
    from hairlib.prior.textures import TextureDataset, scalp_grid_full, texture_to_random_strands
    from hairlib.prior.train_diffusion import load_diffusion, split_textures
    from hairlib.prior.vae import load_strand_vae
    from hairlib.synth.collision import BustCollider

    ds = TextureDataset(a.prior_dir / "textures.npz")
    model = load_diffusion(a.prior_dir / "diffusion.pt").eval()
    vae = load_strand_vae(a.prior_dir / "strand_vae.pt")
    head = template_head()
    col = BustCollider(head.v_template, head.f)
    train_ids, _ = split_textures(ds)
    mask = scalp_grid_full(head, None, 256).mask[4::8, 4::8]
    y, _ = ds.batch(train_ids, np.full((len(train_ids), 2), 4))
    with torch.no_grad():
        z = sample_codes(model, a.samples, y.shape[1], steps=18, churn=0.0, temp=1.0, seed=a.seed)
    out = {"roughness": {"train": roughness(y.numpy(), mask), "samples": roughness(z.numpy(), mask)}}

    s = float(model.latent_scale)
    yd = y[:8] / s
    m8 = torch.as_tensor(mask)[None, None].float()
    gen = torch.Generator().manual_seed(a.seed)
    rows = []
    for sig in (0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0):
        noisy = yd + torch.randn(yd.shape, generator=gen) * sig
        with torch.no_grad():
            den = model(noisy, torch.full((len(yd),), sig))
        n_el = float(m8.sum()) * yd.shape[0] * yd.shape[1]
        rows.append({"sigma": sig, "mse_noisy": float((((noisy - yd) ** 2) * m8).sum() / n_el),
                     "mse_denoised": float((((den - yd) ** 2) * m8).sum() / n_el),
                     "roughness_denoised_code_units": roughness(den.numpy() * s, mask)})
    out["denoiser"] = rows

    lat = ds.on_scalp_latents(train_ids)[::5].astype(np.float64)
    mu = lat.mean(0)
    _, sv, vt = np.linalg.svd(lat - mu, full_matrices=False)
    var = np.cumsum(sv ** 2) / np.sum(sv ** 2)

    def project(codes: torch.Tensor, k: int) -> torch.Tensor:
        V = torch.as_tensor(vt[:k].T, dtype=torch.float32)
        mu_t = torch.as_tensor(mu, dtype=torch.float32)
        c = codes.permute(0, 2, 3, 1) - mu_t
        return (c @ V @ V.T + mu_t).permute(0, 3, 1, 2)

    refs = [texture_to_random_strands(ds.texture(t), ds.mask, head, None, vae, num_strands=1024,
                                      grid_resolution=ds.resolution, seed=k) for k, t in enumerate(train_ids)]
    ref = realism_stats(refs, head, col)
    Z12 = torch.as_tensor(np.stack([np.asarray(ds.texture(t), np.float32) for t in train_ids[:12]]))
    pca = []
    for k in (16, 32, 48, 64):
        zk = project(z, k) if k < z.shape[1] else z
        hs = [texture_to_random_strands(zk[i], np.ones(zk.shape[-2:], bool), head, None, vae, num_strands=1024,
                                        grid_resolution=256, offset=(4, 4), seed=i) for i in range(len(zk))]
        st = realism_stats(hs, head, col)
        row = {"components": k, "variance_kept": float(var[k - 1]), "sample_roughness": roughness(zk.numpy(), mask),
               **{key: st[key] for key in ("inside_share", "deep_share")}, **realism_verdict(st, ref)}
        if k < z.shape[1]:
            Zp = project(Z12, k)
            err = [np.linalg.norm(texture_to_random_strands(Z12[i], ds.mask, head, None, vae, num_strands=512,
                                                            grid_resolution=256, seed=i).as_array()
                                  - texture_to_random_strands(Zp[i], ds.mask, head, None, vae, num_strands=512,
                                                              grid_resolution=256, seed=i).as_array(), axis=-1).mean()
                   for i in range(len(Z12))]
            row["train_decode_error_mm"] = float(np.mean(err) * 1e3)
        pca.append(row)
        print(json.dumps(row), flush=True)
    out["pca"] = pca
    out["reference_training"] = ref
    cmd = "python benchmarks/prior_diagnosis.py " + " ".join(sys.argv[1:])
    write_json(a.json, {"command": cmd, "prior_dir": str(a.prior_dir), "samples": a.samples, **out,
                        "machine": machine_info()})
    print(json.dumps({"roughness": out["roughness"], "denoiser": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
