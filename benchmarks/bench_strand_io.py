"""Time writing and reading a strands file in every format hairlib writes (``hairlib.io.strands``).

    python benchmarks/bench_strand_io.py --strands 10000 --points 100 --repeat 3 \
        --json benchmarks/reports/strand_io_10k.json

The strands are a procedural hairstyle (``hairlib.synth.hairstyle``, straight, medium, seed 0) on the
template head, resampled to ``--points`` points each. Each format is written and read back
``--repeat`` times; the JSON has the median and minimum wall seconds, the file size, and a check
that the read-back points equal the written ones (to float32 precision, or the format's own).
Reported for the README's strand-file I/O row; no target (formats are chosen for interchange).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402

FORMATS = (".hair", ".data", ".ply", ".npz", ".obj", ".usdc", ".usda")


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--strands", type=int, default=10000)
    ap.add_argument("--points", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--formats", nargs="+", default=list(FORMATS))
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)

    from hairlib.head.template import template_head
    from hairlib.io.strands import read_strands, write_strands
    from hairlib.io.strandset import resample_strands
    from hairlib.synth.hairstyle import HairstyleParams, generate_hairstyle

    hs = generate_hairstyle(template_head(), HairstyleParams(num_strands=args.strands, seed=0))
    strands = resample_strands(hs, args.points)
    ref = strands.as_array()
    rows = {}
    with tempfile.TemporaryDirectory() as d:
        for ext in args.formats:
            path = Path(d) / f"strands{ext}"
            w, r = [], []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                write_strands(path, strands)
                w.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                back = read_strands(path)
                r.append(time.perf_counter() - t0)
            err = float(np.abs(back.as_array() - ref).max()) if back.is_uniform and back.points.shape == strands.points.shape else None
            rows[ext] = {"write_median_s": round(statistics.median(w), 4), "write_min_s": round(min(w), 4),
                         "read_median_s": round(statistics.median(r), 4), "read_min_s": round(min(r), 4),
                         "bytes": path.stat().st_size, "max_abs_point_error_m": err}
            print(f"{ext:6s} write {rows[ext]['write_median_s']:.3f} s  read {rows[ext]['read_median_s']:.3f} s  "
                  f"{rows[ext]['bytes'] / 1e6:.1f} MB  max error {err}")
    report = {"benchmark": "strand file I/O", "command": "python benchmarks/bench_strand_io.py " + " ".join(argv or sys.argv[1:]),
              "strands": args.strands, "points": args.points, "repeat": args.repeat, "formats": rows,
              "machine": machine_info()}
    return write_json(args.json, report)


if __name__ == "__main__":
    main()
