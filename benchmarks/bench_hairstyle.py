"""Time the procedural building blocks of synthetic subjects: the template head and a 50k-strand hairstyle.

    python benchmarks/bench_hairstyle.py --strands 50000 --json benchmarks/reports/hairstyle_50k.json

``build_template_head()`` (the procedural FLAME-layout bust, uncached) and
``generate_hairstyle(head, HairstyleParams(style="wavy", length="long", num_strands=N, seed=11))``
(100 points a strand, collisions with the bust resolved), wall and CPU seconds, with the machine's
load. These timings used to be asserted in tests/test_head_template.py and tests/test_hairstyle.py;
they are reported here instead (no target: the synthetic subject as a whole has one, bench_synth.py).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402


def _timed(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, round(time.perf_counter() - t0, 2), round(time.process_time() - c0, 2)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--strands", type=int, default=50000)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    from hairlib.head.template import build_template_head
    from hairlib.synth.hairstyle import HairstyleParams, generate_hairstyle

    head, hw, hc = _timed(build_template_head)
    hs, sw, sc = _timed(lambda: generate_hairstyle(head, HairstyleParams(style="wavy", length="long",
                                                                         num_strands=args.strands, seed=11)))
    report = {"benchmark": "template head and procedural hairstyle",
              "command": "python benchmarks/bench_hairstyle.py " + " ".join(argv if argv is not None else sys.argv[1:]),
              "template_head": {"wall_s": hw, "cpu_s": hc, "vertices": int(len(head.v_template))},
              "hairstyle": {"strands": hs.num_strands, "points": int(len(hs.points)), "wall_s": sw, "cpu_s": sc,
                            "style": "wavy", "length": "long", "seed": 11},
              "machine": machine_info()}
    print(report)
    return write_json(args.json, report)


if __name__ == "__main__":
    main()
