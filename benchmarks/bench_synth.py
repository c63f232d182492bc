"""Time one whole synthetic subject: build, render (RGB + masks + depth) and write.

    python benchmarks/bench_synth.py --views 32 --size 256 --strands 10000 --json results/bench_synth.json

Target (2-core CPU): 32 views at 256 px with 10k strands under 3 minutes; 512 px reported too.
The subject is written to a temporary folder (or ``--out``) in the hairlib scene layout.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import mitsuba
import numpy as np

from hairlib.synth.subject import SyntheticSubjectConfig, build_subject, render_subject, write_subject


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--views", type=int, default=32)
    ap.add_argument("--size", type=int, default=256, help="image width = height, pixels")
    ap.add_argument("--strands", type=int, default=10000)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--style", default="straight")
    ap.add_argument("--length", default="medium", choices=["short", "medium", "long"])
    ap.add_argument("--parting", default="left", choices=["none", "center", "left", "right"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="keep the subject here (default: a temporary folder)")
    ap.add_argument("--json", type=Path, default=None, help="write the timings and machine info here")
    ap.add_argument("--verbose", action="store_true", help="log every view")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(name)s: %(message)s")

    cfg = SyntheticSubjectConfig(style=args.style, length=args.length, parting=args.parting, num_strands=args.strands,
                                 num_views=args.views, width=args.size, height=args.size, seed=args.seed, spp=args.spp)
    with tempfile.TemporaryDirectory(prefix="bench_synth_") as tmp:
        out = args.out if args.out is not None else Path(tmp) / "subject"
        c0 = time.process_time()
        t0 = time.perf_counter()
        geom = build_subject(cfg)
        t1 = time.perf_counter()
        views = render_subject(cfg, geom)
        t2 = time.perf_counter()
        write_subject(out, cfg, geom, views, overwrite=True)
        t3 = time.perf_counter()
        cpu = time.process_time() - c0
    total = t3 - t0
    hair_cover = float(np.mean([v.hair_mask.mean() for v in views]))
    print(f"synthetic subject: {args.views} views at {args.size} px, {geom.strands.num_strands} strands, spp {args.spp}")
    print(f"  build (head + hairstyle + rig) {t1 - t0:.1f} s, render {t2 - t1:.1f} s "
          f"({(t2 - t1) / args.views:.2f} s per view), write {t3 - t2:.1f} s")
    print(f"  total {total:.1f} s wall ({total / args.views:.2f} s per view), {cpu:.1f} s CPU over all threads; "
          f"mean hair coverage {100 * hair_cover:.1f}% of pixels; load average now {os.getloadavg()[0]:.1f}")
    result = {
        "views": args.views, "size": args.size, "strands": int(geom.strands.num_strands), "spp": args.spp,
        "style": args.style, "length": args.length, "parting": args.parting, "seed": args.seed,
        "seconds_build": t1 - t0, "seconds_render": t2 - t1, "seconds_write": t3 - t2, "seconds_total": total, "cpu_seconds_total": cpu,
        "seconds_per_view": total / args.views, "seconds_render_per_view": (t2 - t1) / args.views,
        "mean_hair_coverage": hair_cover,
        "platform": platform.platform(), "python": sys.version.split()[0], "cpu_count": os.cpu_count(),
        "load_average": list(os.getloadavg()), "mitsuba": mitsuba.__version__, "numpy": np.__version__,
    }
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
