"""One preview `fine` job on a subject of a finished make run with `fine.lr` replaced (issue #16 study).

    .venv/bin/python benchmarks/fine_lr_study.py synth_straight_medium 3e-4 /work/exp/straight_lr3e-4 [RESULTS]

RESULTS defaults to /work/run1/results (the fc1ec0c make run); OUT gets the rule's outputs and OUT.log.
The environment variable W_ORIENT, when set, replaces fine.losses.w_orient.
"""
import sys, dataclasses
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline.fine import fine
from hairlib.fine.config import PROFILES
subj, lr, out = sys.argv[1], float(sys.argv[2]), sys.argv[3]
results = sys.argv[4] if len(sys.argv) > 4 else "/work/run1/results"
R = f"{results}/{subj}"
setup_logging(out + ".log")
import os
cfg = dataclasses.replace(PROFILES["preview"], lr=lr)
if os.environ.get("W_ORIENT"):
    cfg = dataclasses.replace(cfg, losses=dataclasses.replace(cfg.losses, w_orient=float(os.environ["W_ORIENT"])))
fine(R + "/scene", R + "/coarse", R + "/surface", R + "/head", f"{results}/prior/strand_vae.pt",
     f"{results}/prior/diffusion.pt", out, method="fine", cfg=cfg, profile="preview", device="cpu",
     masks_dir=R + "/masks", threads=2)
