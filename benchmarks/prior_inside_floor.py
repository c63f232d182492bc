"""How much of the prior's inside-the-bust share its training data already has (issue #16 target:
points 1..L-1 of sampled hairstyles inside the bust < 1 %).

The prior's realism report compares samples with the *decoded* training textures. This script splits
that reference: the procedural hairstyles as grown (before the strand VAE), and the same hairstyles
encoded into scalp textures and decoded back as the report decodes them (1024 strands at random
on-scalp texels, ``hairlib.prior.realism.realism_stats`` on the template bust).

    .venv/bin/python benchmarks/prior_inside_floor.py results/prior/strand_vae.pt OUT.json [--hairstyles 12]

The hairstyles are the preview profile's first ``--hairstyles`` ones (``hairstyle_textures``' seeds and
parameters; no augmentation).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("vae", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--hairstyles", type=int, default=12)
    a = ap.parse_args()

    from hairlib.head.template import template_head
    from hairlib.io.strandset import StrandSet
    from dataclasses import replace

    from hairlib.pipeline.prior import texture_hairstyle_params
    from hairlib.prior.config import TEXTURE_PROFILES
    from hairlib.prior.realism import realism_stats
    from hairlib.prior.textures import hairstyle_to_texture, texture_to_random_strands
    from hairlib.prior.vae import load_strand_vae
    from hairlib.synth.collision import BustCollider
    from hairlib.synth.hairstyle import generate_hairstyle

    t0 = time.perf_counter()
    params_all = texture_hairstyle_params(replace(TEXTURE_PROFILES["preview"], num_hairstyles=a.hairstyles))
    head = template_head()
    vae = load_strand_vae(a.vae, "cpu")
    collider = BustCollider(head.v_template, head.f)
    raw, dec, per = [], [], []
    for k, params in enumerate(params_all):
        s = generate_hairstyle(head, params)
        Z, mask = hairstyle_to_texture(s, head, None, vae)
        d = texture_to_random_strands(Z, mask, head, None, vae, num_strands=1024, grid_resolution=Z.shape[1], seed=k)
        arr = s.as_array()
        idx = np.random.default_rng(k).choice(len(arr), min(1024, len(arr)), replace=False)
        r = StrandSet.from_array(arr[idx])
        raw.append(r)
        dec.append(d)
        one = lambda x: realism_stats([x], head, collider)["inside_share"]  # noqa: E731
        per.append({"style": params.style, "length": params.length, "raw_inside": one(r), "decoded_inside": one(d)})
        print(per[-1], flush=True)
    out = {"hairstyles": a.hairstyles, "vae": str(a.vae), "raw": realism_stats(raw, head, collider),
           "decoded": realism_stats(dec, head, collider), "per_hairstyle": per,
           "seconds": round(time.perf_counter() - t0, 1), "machine": machine_info(),
           "command": "python benchmarks/prior_inside_floor.py " + " ".join(sys.argv[1:])}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps({k: out[k] for k in ("raw", "decoded")}, indent=1))


if __name__ == "__main__":
    main()
