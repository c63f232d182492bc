"""Continue a finished diffusion-prior run to more steps and write its report (issue #16: does longer help?).

    mkdir -p OUT && cp -r <prior>/runs/diffusion-<hash>/checkpoints OUT/
    .venv/bin/python benchmarks/train_diffusion_longer.py --prior-dir <prior> --out OUT --steps 7200 --threads 1

The run resumes from the newest checkpoint in OUT (the step-2400 one of the preview run), trains the
``preview`` profile's model with ``steps`` replaced, and writes ``OUT/diffusion.pt`` and
``OUT/reports/diffusion_eval.{csv,md}`` (the prior's own report: denoising gain and realism).
The inverse-decay learning rate depends on the step only, not on the total, so the resumed run is the
longer run.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--prior-dir", type=Path, required=True, help="folder with textures.npz and strand_vae.pt")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--steps", type=int, required=True)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    logging.basicConfig(level=logging.INFO)
    from hairlib.prior.train_diffusion import train_diffusion_prior

    train_diffusion_prior(a.prior_dir / "textures.npz", a.prior_dir / "strand_vae.pt", a.out, profile="preview",
                          device="cpu", overrides={"steps": int(a.steps)}, num_threads=int(a.threads))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
