"""Where Stage II's latent codes end up (issue #16): the strand-VAE codes of a finished ``fine`` fit (every
texel of the fitted Z_geom inside the scalp texture) against the codes of the subject's own ground-truth
strands (encoded as :mod:`benchmarks.vae_ceiling` does, z = mu in the fitted scalp's TBN frames).
Fitted codes far outside the ground truth's spread decode to strands the VAE never saw.

    .venv/bin/python benchmarks/fine_code_stats.py --vae /work/run4/results/prior/strand_vae.pt \
        --fit synth_straight_medium=/work/run4/results/synth_straight_medium:/work/run4/results/synth_straight_medium/fine/fine/checkpoints/ckpt_step500.pt \
        --json benchmarks/reports/fine_ablation/code_stats_d777f67.json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402


def stats(z: np.ndarray) -> dict[str, float]:
    """Mean |z|, mean per-dimension std and norm of the mean vector of (N, C) codes."""
    return {"mean_abs": round(float(np.abs(z).mean()), 3), "per_dim_std": round(float(z.std(0).mean()), 3),
            "mean_vector_norm": round(float(np.linalg.norm(z.mean(0))), 3),
            "norm_p50": round(float(np.median(np.linalg.norm(z, axis=1))), 3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vae", required=True)
    ap.add_argument("--fit", action="append", required=True,
                    help="NAME=SUBJECT_DIR:CHECKPOINT (SUBJECT_DIR holds scene/ and head/; the fine checkpoint)")
    ap.add_argument("--json", type=Path, required=True)
    a = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    from vae_ceiling import gt_codes

    from hairlib.fine.config import PROFILES
    from hairlib.fine.decode import load_fitted_head
    from hairlib.fine.trainer import FineModel
    from hairlib.prior.textures import scalp_grid_full
    from hairlib.prior.vae import load_strand_vae

    vae = load_strand_vae(a.vae)
    cfg = PROFILES["preview"]
    out = {"vae": a.vae, "fits": {}, "command": " ".join(sys.argv), "machine": machine_info()}
    for item in a.fit:
        name, rest = item.split("=", 1)
        subj, ckpt = rest.split(":", 1)
        subj = Path(subj)
        head, verts = load_fitted_head(subj / "head")
        _, z_gt, _ = gt_codes(subj, vae)
        state = torch.load(ckpt, map_location="cpu", weights_only=False)
        sd = state.get("model", state)
        model = FineModel(cfg)
        res = model.load_state_dict({k: v for k, v in sd.items() if k.startswith("texture.")}, strict=False)
        if any(k.startswith("texture.") for k in res.missing_keys):
            raise SystemExit(f"{ckpt}: no texture U-Net weights in it (missing {res.missing_keys[:3]} ...)")
        with torch.no_grad():
            Zg, _ = model.textures()
        mask = np.asarray(scalp_grid_full(head, verts, cfg.texture_resolution).mask, bool).reshape(-1)
        z_fit = Zg.reshape(Zg.shape[0], -1).T.numpy()[mask]
        out["fits"][name] = {"checkpoint": ckpt, "gt_codes": stats(z_gt), "fitted_texels": stats(z_fit),
                             "gt_strands": int(len(z_gt)), "scalp_texels": int(mask.sum())}
        print(name, out["fits"][name])
    write_json(a.json, out)


if __name__ == "__main__":
    main()
