"""Stage II diagnosis on a finished run: how the strands of each method sit in Stage I's fields.

For every subject and method of a results folder (and the ground truth), on every 20th strand
resampled to 100 points: the share of points inside f_hair (Stage I's hair SDF), the mean
|b . beta| of the segment directions b against Stage I's orientation field beta (1 = aligned, 0.5 =
random directions in 3D), the mean |cos| between consecutive segments (1 = smooth; it tells a strand
that zig-zags from one that runs smoothly in the wrong direction), and the mean strand length. The ground-truth row says what the fields
allow (issue #16's diagnosis of a `fine` that scores below the baselines).

    .venv/bin/python benchmarks/fine_diagnosis.py /work/run1/results --methods fine prior_sample field_trace \
        --json benchmarks/reports/make_run_preview_fc1ec0c/fine_diagnosis.json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402


def abs_cos_beta(arr: np.ndarray, grid) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Segment start points p (M, 3), unit directions b (M, 3) and |b . beta(p)| (M,) of (N, L, 3) strands."""
    p = torch.from_numpy(np.ascontiguousarray(arr[:, :-1]).reshape(-1, 3)).float()
    b = torch.from_numpy(np.ascontiguousarray(arr[:, 1:] - arr[:, :-1]).reshape(-1, 3)).float()
    b = b / b.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    with torch.no_grad():
        return p, b, (b * grid.beta(p)).sum(-1).abs()


def strand_stats(path: Path, grid, every: int = 20) -> dict:
    """Share inside f_hair, mean |b . beta| and mean length (m) of the strands in ``path``."""
    from hairlib.io.strands import read_strands
    from hairlib.io.strandset import resample_strands

    arr = resample_strands(read_strands(path), 100).as_array()[::every]
    p, b, cos = abs_cos_beta(arr, grid)
    with torch.no_grad():
        inside = grid.query(p) < 0
    d = b.reshape(len(arr), -1, 3)
    smooth = (d[:, 1:] * d[:, :-1]).sum(-1).abs().mean()  # 1 = no kinks between consecutive segments
    return {"strands": int(len(arr)), "inside_f_hair": round(float(inside.float().mean()), 3),
            "mean_abs_cos_beta": round(float(cos.mean()), 3),
            "mean_abs_cos_consecutive_segments": round(float(smooth), 3),
            "mean_length_m": round(float(np.linalg.norm(arr[:, 1:] - arr[:, :-1], axis=-1).sum(1).mean()), 4)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", type=Path, help="a run's results/ folder")
    ap.add_argument("--subjects", nargs="*", default=None, help="default: every folder with coarse/ and fine/")
    ap.add_argument("--methods", nargs="+", default=["fine", "prior_sample", "field_trace"])
    ap.add_argument("--extra", nargs="*", default=[], help="more strands files as SUBJECT=LABEL=PATH")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    from hairlib.coarse.grids import load_grid
    from hairlib.io.scene import load_scene

    subjects = a.subjects or sorted(p.name for p in a.results.iterdir() if (p / "coarse" / "hair_sdf.npz").is_file() and (p / "fine").is_dir())
    extra: dict[str, list[tuple[str, Path]]] = {}
    for e in a.extra:
        s, label, path = e.split("=", 2)
        extra.setdefault(s, []).append((label, Path(path)))
    rows = []
    for s in subjects:
        root = a.results / s
        grid = load_grid(root / "coarse" / "hair_sdf.npz")
        files = [("gt", Path(load_scene(root / "scene").gt_strands))]
        files += [(m, root / "fine" / m / "strands.hair") for m in a.methods]
        files += extra.get(s, [])
        for label, path in files:
            if not path.is_file():
                raise FileNotFoundError(f"{path}: no strands for subject {s}, method {label}")
            row = {"subject": s, "method": label, **strand_stats(path, grid)}
            print(row, flush=True)
            rows.append(row)
    write_json(a.json, {"machine": machine_info(), "results": str(a.results), "rows": rows})


if __name__ == "__main__":
    main()
