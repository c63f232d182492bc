"""The strand VAE's ceiling on a subject (issue #16): encode the ground-truth strands with the trained
VAE (z = mu, in the TBN frames of the fitted scalp), decode them, put them back on their own roots and
score them as the workflow scores Stage II (``hairlib.pipeline.evaluate``). No latent texture that the
decoder turns into strands can beat this: it is the best Stage II could reach with this decoder, given
every strand's own code. The GT resampled to the decoder's point count is scored too (the resampling's
own loss).

    .venv/bin/python benchmarks/vae_ceiling.py /work/run4/results/synth_curly_short \
        --vae /work/run4/results/prior/strand_vae.pt --out benchmarks/reports/fine_ablation/vae_ceiling_curly
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402


def gt_codes(subject: Path, vae) -> tuple[np.ndarray, np.ndarray, object]:
    """The subject's GT strands resampled to the decoder's points (N, L, 3), their codes z = mu (N, C) in
    the fitted scalp's TBN frames, and the ``align_strands`` result (local, face_idx, roots) as a tuple."""
    from hairlib.fine.decode import load_fitted_head
    from hairlib.io.scene import load_scene
    from hairlib.io.strands import read_strands
    from hairlib.io.strandset import resample_strands
    from hairlib.prior.alignment import align_strands, scalp_frames
    from hairlib.prior.vae import encode_strands

    head, verts = load_fitted_head(subject / "head")
    frames = scalp_frames(head, verts)
    gt = resample_strands(read_strands(load_scene(subject / "scene").gt_strands), vae.num_points).as_array()
    aligned = align_strands(gt, frames)
    return gt, encode_strands(vae, aligned[0]), (frames, *aligned)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("subject", type=Path, help="results/<subject> folder with scene/ and head/")
    ap.add_argument("--vae", required=True)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, required=True, help="output stem (.csv, .json)")
    a = ap.parse_args()
    import pandas as pd
    import torch

    torch.set_num_threads(a.threads)
    from hairlib.io.strands import write_strands
    from hairlib.io.strandset import StrandSet
    from hairlib.pipeline.evaluate import evaluate
    from hairlib.prior.alignment import unalign_strands
    from hairlib.prior.vae import decode_latents, load_strand_vae

    vae = load_strand_vae(a.vae)
    t0 = time.perf_counter()
    gt, z, (frames, _, face_idx, roots) = gt_codes(a.subject, vae)
    rec_local = decode_latents(vae, z)
    rec = unalign_strands(rec_local, frames, roots, face_idx)
    point_err_mm = float(np.linalg.norm(rec - gt, axis=-1).mean() * 1e3)
    len_gt = np.linalg.norm(np.diff(gt, axis=1), axis=-1).sum(1)
    len_rec = np.linalg.norm(np.diff(rec, axis=1), axis=-1).sum(1)
    t_codec = time.perf_counter() - t0
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, arr in (("gt_resampled", gt), ("vae_reconstruction", rec)):
            p = Path(tmp) / f"{name}.hair"
            write_strands(p, StrandSet.from_array(arr))
            tab = evaluate(p, a.subject / "scene", a.subject.name, name, Path(tmp) / f"{name}.csv", threads=a.threads)
            rows.append(tab)
    table = pd.concat(rows, ignore_index=True)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(a.out.with_suffix(".csv"), index=False)
    res = {"subject": a.subject.name, "vae": str(a.vae), "strands": int(len(gt)), "points_per_strand": int(vae.num_points),
           "point_error_mm_mean": round(point_err_mm, 3),
           "length_m_mean": {"gt": round(float(len_gt.mean()), 4), "reconstruction": round(float(len_rec.mean()), 4)},
           "fscore": {f"{r.method} {r.d_mm:g}/{r.a_deg:g}": round(float(r.fscore), 2) for r in table.itertuples()},
           "codec_seconds": round(t_codec, 1), "command": " ".join(sys.argv), "machine": machine_info(threads=a.threads)}
    write_json(a.out.with_suffix(".json"), res)
    print(json.dumps({k: res[k] for k in ("subject", "point_error_mm_mean", "length_m_mean", "fscore")}, indent=1))


if __name__ == "__main__":
    main()
