"""The visible-surface rule on the GT oracle's grids: surface recall / precision (issue #13) and timings.

    .venv/bin/hairlib synth /tmp/s1 --style straight --length medium --views 16 --size 256 --seed 1
    .venv/bin/hairlib landmarks /tmp/s1 /tmp/s1_lmk --backend synthetic
    .venv/bin/hairlib fit-head /tmp/s1 /tmp/s1_lmk /tmp/s1_head --device cpu
    .venv/bin/python benchmarks/bench_surface.py --scene /tmp/s1 --head /tmp/s1_head \
        --json benchmarks/reports/surface_oracle.json

Stage I is replaced by ``hairlib.coarse.oracle`` (f_hair = distance to the GT strands minus 4 mm,
f_bust = signed distance to the GT bust; preview profile, 128 samples on the long side), so the
figures isolate the surface rule: marching cubes, per-vertex visibility from the 16 training views
plus 3 top cameras, the keep rule (``min_views``, ``keep_faces``, ``occlusion_eps``), the optional
remesh, 60k samples and the scalp cut (``hairlib.surface``, the ``--profile``'s values; the variants
are compared in benchmarks/bench_surface_variants.py). Then every figure of ``hairlib.coarse.evaluate``
is computed on the result, surface recall (share of the first-layer-visible GT strand points within
5 mm of S) and precision (share of S's samples within 5 mm of a GT strand point) among them; the orientation
figures use the oracle's beta and Gabor maps computed here (``hairlib.preprocess.orientation``,
masked by the scene's GT hair masks). Held-out views for the IoU: none (the oracle trains on no
view), so the IoU is over all views. Wall and CPU seconds per step; the machine is shared.

``--strand-radius-mm R`` scores the oracle with another hair thickness: its f_hair is the distance to
the GT strands minus 4 mm, so f_hair + (4 - R) mm is exactly the oracle of radius R (same distance
field, no rebuild); ``--reuse`` keeps an oracle already built in ``--work``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402


def timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, round(time.perf_counter() - w, 2), round(time.process_time() - c, 2)


def main(argv: list[str] | None = None) -> dict:
    import torch

    from hairlib.coarse.evaluate import evaluate_coarse_details
    from hairlib.coarse.oracle import PROFILES as ORACLE_PROFILES, build_oracle
    from hairlib.preprocess.orientation import compute_orientation_dir
    from hairlib.surface.config import PROFILES
    from hairlib.surface.extract import extract_surface

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", type=Path, required=True, help="synthetic scene folder (hairlib synth)")
    ap.add_argument("--head", type=Path, required=True, help="its head fit folder (hairlib fit-head)")
    ap.add_argument("--profile", default="preview", choices=["test", "preview", "paper"])
    ap.add_argument("--work", type=Path, default=None, help="keep the coarse/surface/orientation folders here")
    ap.add_argument("--strand-radius-mm", type=float, default=None,
                    help="score the oracle of this strand radius (shifted f_hair; default: the oracle's own)")
    ap.add_argument("--reuse", action="store_true", help="reuse the oracle grids already in --work/coarse")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    work = args.work or Path(tempfile.mkdtemp(prefix="bench_surface_"))
    work.mkdir(parents=True, exist_ok=True)
    coarse, surface, orient = work / "coarse", work / "surface", work / "orientation"
    res: dict = {"command": "python benchmarks/bench_surface.py " + " ".join(argv if argv is not None else sys.argv[1:]),
                 "scene": str(args.scene), "profile": args.profile, "steps": {}}
    ocfg = ORACLE_PROFILES[args.profile]
    if not (args.reuse and (coarse / "hair_sdf.npz").is_file()):
        _, w, c = timed(lambda: build_oracle(args.scene, args.head, coarse, ocfg))
        res["steps"]["oracle_grids"] = {"wall_s": w, "cpu_s": c}
    res["oracle_strand_radius_mm"] = ocfg.strand_radius * 1e3
    if args.strand_radius_mm is not None:
        import shutil

        import numpy as np

        from hairlib.coarse.grids import load_grid, save_grid
        from hairlib.surface.isosurface import sdf_mesh

        shifted = work / f"coarse_r{args.strand_radius_mm:g}mm"
        shutil.rmtree(shifted, ignore_errors=True)
        shutil.copytree(coarse, shifted)
        cfg_file = shifted / "config.json"  # the copy's config names the radius it now has
        if cfg_file.is_file():
            c = json.loads(cfg_file.read_text())
            c["strand_radius"] = args.strand_radius_mm * 1e-3
            cfg_file.write_text(json.dumps(c, indent=2) + "\n")
        g = load_grid(coarse / "hair_sdf.npz")
        sdf = g.sdf.numpy() + np.float32(ocfg.strand_radius - args.strand_radius_mm * 1e-3)
        save_grid(shifted / "hair_sdf.npz", sdf, g.bbox_min.numpy(), g.bbox_max.numpy(), g.orientation.numpy())
        from hairlib.coarse.grids import SDFGrid

        sdf_mesh(SDFGrid(torch.as_tensor(sdf), g.bbox_min, g.bbox_max)).export(shifted / "hair.ply")
        coarse, surface = shifted, work / f"surface_r{args.strand_radius_mm:g}mm"
        res["oracle_strand_radius_mm"] = args.strand_radius_mm
    surface.mkdir(exist_ok=True)
    m, w, c = timed(lambda: extract_surface(coarse, args.scene, args.head, surface, PROFILES[args.profile]))
    res["steps"]["visible_surface"] = {"wall_s": w, "cpu_s": c}
    res["surface"] = m
    if not orient.is_dir():
        _, w, c = timed(lambda: compute_orientation_dir(args.scene, orient, masks_dir=args.scene / "masks"))
        res["steps"]["gabor_maps"] = {"wall_s": w, "cpu_s": c}
    (metrics, details), w, c = timed(lambda: evaluate_coarse_details(coarse, surface, args.scene, orient,
                                                                     subject=args.scene.name))
    res["steps"]["coarse_metrics"] = {"wall_s": w, "cpu_s": c}
    res["metrics"] = metrics
    res["metrics_details"] = details
    res["targets"] = {"surface_recall": ">= 0.95", "surface_precision": ">= 0.90"}
    res["machine"] = machine_info()
    print(json.dumps({k: res[k] for k in ("metrics", "steps")}, indent=2, default=str))
    return write_json(args.json, res)


if __name__ == "__main__":
    main()
