"""Train a preview diffusion prior with more hairstyles or a wider denoiser (issue #16: prior realism).

    .venv/bin/python benchmarks/prior_capacity_study.py --prior-dir /work/run4/results/prior --out OUT \
        [--hairstyles 120] [--set unet.model_channels=64] [--threads 1]
    .venv/bin/python benchmarks/bench_prior_realism.py --prior-dir OUT --samples 16 --settings steps=18 \
        --json OUT/realism.json --md OUT/realism.md

``--prior-dir`` holds a finished prior (``strand_vae.pt``, ``textures.npz``). With ``--hairstyles N`` a
new texture dataset of N procedural hairstyles (the preview's 3,000 strands and 2 augmented copies
each, rule ``hairstyle_textures``'s recipe) is encoded by that VAE into ``OUT/textures.npz``; without it
the old textures are linked. The denoiser is then trained with the preview profile and the ``--set``
overrides of config section ``diffusion`` (``OUT/run/``, the trainer's own report in
``OUT/run/reports/``), and ``OUT`` gets ``diffusion.pt`` and ``strand_vae.pt`` so that
``bench_prior_realism.py`` scores it as it scores the shipped prior. ``OUT/study.json`` records the
command, the overrides, the wall time of each part and the machine.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, parse_sets, write_json  # noqa: E402


def link(src: Path, dst: Path) -> None:
    if dst.is_symlink() or dst.exists():
        dst.unlink()
    dst.symlink_to(src.resolve())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--prior-dir", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--hairstyles", type=int, default=0, help="new texture dataset of this many hairstyles (0: reuse)")
    ap.add_argument("--set", dest="sets", action="append", default=[], help="diffusion config override KEY=VALUE")
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()

    import logging

    logging.basicConfig(level=logging.INFO)
    from hairlib.pipeline.prior import hairstyle_textures
    from hairlib.prior.config import TEXTURE_PROFILES
    from hairlib.prior.train_diffusion import train_diffusion_prior
    from hairlib.stage_config import config_dict

    a.out.mkdir(parents=True, exist_ok=True)
    vae = a.prior_dir / "strand_vae.pt"
    if not vae.is_file():
        raise SystemExit(f"{vae}: no strand VAE in --prior-dir")
    report = {"command": "python benchmarks/prior_capacity_study.py " + " ".join(sys.argv[1:]),
              "prior_dir": str(a.prior_dir), "hairstyles": a.hairstyles, "overrides": parse_sets(a.sets),
              "machine": machine_info(), "seconds": {}}
    textures = a.out / "textures.npz"
    t0 = time.perf_counter()
    if a.hairstyles > 0:
        if not textures.is_file() or textures.is_symlink():
            cfg = {**config_dict(TEXTURE_PROFILES["preview"]), "num_hairstyles": int(a.hairstyles)}
            hairstyle_textures(vae, textures, cfg, device="cpu", threads=a.threads)
    else:
        link(a.prior_dir / "textures.npz", textures)
    report["seconds"]["textures"] = round(time.perf_counter() - t0, 1)
    t0 = time.perf_counter()
    pt = train_diffusion_prior(textures, vae, a.out / "run", profile="preview", device="cpu",
                               overrides=report["overrides"], num_threads=a.threads)
    report["seconds"]["diffusion_with_report"] = round(time.perf_counter() - t0, 1)
    link(pt, a.out / "diffusion.pt")
    link(vae, a.out / "strand_vae.pt")
    write_json(a.out / "study.json", report)
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
