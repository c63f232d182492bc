"""Mean length (m) and mean curvature (rad/m: summed turning angle over length) of strand files, every
k-th strand (issue #16: how the curly fits and baselines differ in shape from the ground truth).

    .venv/bin/python benchmarks/strand_shape_stats.py OUT.json LABEL=FILE.hair [LABEL=FILE.hair ...] [--every-k 0]

``--every-k 0`` (default) takes about 3,000 strands spread over each file.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info  # noqa: E402


def shape_stats(path: Path, every: int = 0) -> dict:
    """Mean length and curvature of every ``every``-th strand of a strand file (0: about 3,000 strands)."""
    from hairlib.io.strands import read_strands

    st = read_strands(path)
    step = every if every > 0 else max(1, st.num_strands // 3000)
    lengths, curv = [], []
    for i in range(0, st.num_strands, step):
        p = np.asarray(st.strand(i), np.float64)
        d = np.diff(p, axis=0)
        seg = np.linalg.norm(d, axis=1)
        if len(seg) < 2 or seg.sum() <= 0:
            continue
        t = d / np.maximum(seg[:, None], 1e-12)
        turn = np.arccos(np.clip((t[1:] * t[:-1]).sum(1), -1.0, 1.0)).sum()
        lengths.append(seg.sum())
        curv.append(turn / seg.sum())
    return {"file": str(path), "strands_used": len(lengths), "mean_length_m": round(float(np.mean(lengths)), 4),
            "mean_curvature_rad_per_m": round(float(np.mean(curv)), 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", type=Path)
    ap.add_argument("files", nargs="+", help="LABEL=FILE")
    ap.add_argument("--every-k", type=int, default=0)
    a = ap.parse_args()
    rows = {}
    for item in a.files:
        label, _, f = item.partition("=")
        rows[label] = shape_stats(Path(f), a.every_k)
        print(label, rows[label])
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps({"rows": rows, "machine": machine_info(),
                                 "command": "python benchmarks/strand_shape_stats.py " + " ".join(sys.argv[1:])}, indent=2) + "\n")


if __name__ == "__main__":
    main()
