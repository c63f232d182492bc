"""The exports a user opens, read back through Blender's bpy: counts and times per format.

    python benchmarks/bench_export.py --strands 10000 --points 33 --json benchmarks/reports/export_bpy.json

A procedural hairstyle (``hairlib.synth.hairstyle``, straight, medium, seed 0) on the template head is
trimmed at the bust (``hairlib.export.clean`` on the template head's mesh, 1 mm tolerance), written as
``.hair``, ``.ply``, ``.obj``, ``.usdc``, ``.usda`` (``hairlib.io.strands``) and ``.abc``
(``hairlib.export.blender``, bpy 4.5 in ``.venv-bpy``), and every file is imported back through bpy
(``bpy_worker.py`` read mode). The JSON lists per format the counts Blender sees (curves / points, or
mesh vertices / edges), the expected ones, whether they match exactly, and the wall seconds of
writing and of the import subprocess (Blender start-up included). No target: a check, reported.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--strands", type=int, default=10000)
    ap.add_argument("--points", type=int, default=33)
    ap.add_argument("--venv", default=".venv-bpy")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)

    import trimesh

    from hairlib.export.blender import read_back, write_alembic
    from hairlib.export.clean import sdf_from_mesh, trim_inside
    from hairlib.head.template import template_head
    from hairlib.io.strands import write_strands
    from hairlib.io.strandset import resample_strands
    from hairlib.synth.hairstyle import HairstyleParams, generate_hairstyle

    head = template_head()
    hs = resample_strands(generate_hairstyle(head, HairstyleParams(num_strands=args.strands, seed=0)), args.points)
    mesh = trimesh.Trimesh(head.v_template, head.f, process=False)
    t0 = time.perf_counter()
    try:
        strands, rep = trim_inside(hs, sdf_from_mesh(mesh), 0.001)
        clean = {**rep.as_dict(), "seconds": round(time.perf_counter() - t0, 2), "bust": "template head mesh"}
    except ValueError as e:  # the template bust is open at the neck: report it and export untrimmed
        strands, clean = hs, {"skipped": str(e)}
    N, P = strands.num_strands, int(strands.counts.sum())
    rows = {}
    with tempfile.TemporaryDirectory() as d:
        for ext in ("hair", "ply", "obj", "usdc", "usda", "abc"):
            path = Path(d) / f"strands.{ext}"
            t0 = time.perf_counter()
            if ext == "abc":
                write_alembic(path, strands, venv=args.venv)
            else:
                write_strands(path, strands)
            tw = time.perf_counter() - t0
            if ext == "hair":  # Blender has no .hair importer
                rows[ext] = {"write_s": round(tw, 3), "bpy": "no importer"}
                continue
            t0 = time.perf_counter()
            objs = read_back(path, venv=args.venv)
            tr = time.perf_counter() - t0
            if ext in ("abc", "usdc", "usda"):
                got = [(o["curves"], o["points"]) for o in objs if o["type"] == "CURVES"]
                expect = [(N, P)]
                kind = "hair curves (curves, points)"
            else:
                got = [(o["vertices"], o["edges"]) for o in objs if o["type"] == "MESH"]
                expect = [(P, P - N)]
                kind = "mesh (vertices, edges)"
            rows[ext] = {"blender_sees": kind, "counts": got, "expected": expect, "exact": got == expect,
                         "write_s": round(tw, 3), "bpy_import_s": round(tr, 2), "bytes": path.stat().st_size}
    report = {"command": "python benchmarks/bench_export.py " + " ".join(argv if argv is not None else sys.argv[1:]),
              "machine": machine_info(), "strands": N, "points": P, "clean": clean, "formats": rows}
    write_json(args.json, report)
    for ext, r in rows.items():
        print(ext, r)
    return report


if __name__ == "__main__":
    main()
