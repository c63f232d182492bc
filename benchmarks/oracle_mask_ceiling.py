"""How far a solid hair volume can go on Stage I's mask figures (issue #13, "Measured": hair IoU >= 0.90,
bust IoU >= 0.95 on held-out views).

Builds the GT oracle's fields (``hairlib.coarse.oracle``: f_hair = distance to the GT strands minus a
radius, f_bust = signed distance to the GT bust) at several grid resolutions and radii, meshes them by
marching cubes and scores them with Stage I's own code (``hairlib.coarse.evaluate.mask_ious``: first-hit
masks of the joined meshes against the GT masks >= 0.5, pooled over views). Nothing is trained: any
gap left is the representation's (a closed surface around strands that the synthetic renders show
with gaps between them), not the fit's.

    .venv/bin/python benchmarks/oracle_mask_ceiling.py /work/oracle/results/synth_straight_medium/scene \
        --variants 128:0.004 128:0.002 256:0.002 256:0.001 --holdout 2 10 \
        --json benchmarks/reports/coarse_study/oracle_mask_ceiling_straight.json

Each variant is RESOLUTION:RADIUS (samples along the grid's longest side, metres; the radius is raised to
0.87 voxel, see ``effective_radius``). Writes one JSON row per variant: held-out and all-view IoUs, the
effective radius, the voxel size and the seconds.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    from hairlib.coarse.evaluate import mask_ious
    from hairlib.coarse.oracle import OracleConfig, bust_field, effective_radius, hair_field, marching_cubes_mesh
    from hairlib.io.meshes import read_mesh
    from hairlib.io.scene import load_scene
    from hairlib.io.strands import read_strands
    from hairlib.io.images import read_mask

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", type=Path, help="a synthetic subject's scene folder (gt/strands.*, gt/bust.obj, masks/)")
    ap.add_argument("--variants", nargs="+", default=["128:0.004"], help="RESOLUTION:RADIUS_M")
    ap.add_argument("--holdout", type=int, nargs="*", default=[2, 10], help="view indices scored as 'held out'")
    ap.add_argument("--json", type=Path, required=True)
    a = ap.parse_args(argv)

    scene = load_scene(a.scene)
    if scene.gt_strands is None or scene.gt_bust is None or scene.hair_mask_paths is None:
        raise SystemExit(f"{a.scene}: needs gt/strands.*, gt/bust.obj and masks/ (a synthetic subject)")
    strands = read_strands(scene.gt_strands)
    bust = read_mesh(scene.gt_bust)
    hair_m = [read_mask(p) for p in scene.hair_mask_paths]
    bust_m = [read_mask(p) for p in scene.bust_mask_paths]
    views = {"holdout": list(a.holdout), "all": list(range(scene.num_views))}
    rows, bust_cache = [], {}
    for spec in a.variants:
        res_s, rad_s = spec.split(":")
        cfg = OracleConfig(resolution=int(res_s), strand_radius=float(rad_s))
        t0 = time.perf_counter()
        sdf_h, _, lo_h, hi_h = hair_field(strands, cfg)
        if cfg.resolution not in bust_cache:
            sdf_b, lo_b, hi_b = bust_field(bust, cfg)
            bust_cache[cfg.resolution] = trimesh.Trimesh(*marching_cubes_mesh(sdf_b, lo_b, hi_b), process=False)
        hair_mesh = trimesh.Trimesh(*marching_cubes_mesh(sdf_h, lo_h, hi_h), process=False)
        row = {"variant": spec, "resolution": cfg.resolution, "strand_radius_m": cfg.strand_radius,
               "effective_radius_m": round(effective_radius(cfg, lo_h, hi_h), 5),
               "hair_voxel_m": round(float((hi_h - lo_h).max() / (max(sdf_h.shape) - 1)), 5)}
        for tag, idx in views.items():
            h, b = mask_ious(hair_mesh, bust_cache[cfg.resolution], [scene.cameras[i] for i in idx],
                             [hair_m[i] for i in idx], [bust_m[i] for i in idx])
            row[f"hair_iou_{tag}"], row[f"bust_iou_{tag}"] = round(h, 4), round(b, 4)
        row["seconds"] = round(time.perf_counter() - t0, 1)
        print(json.dumps(row), flush=True)
        rows.append(row)
    out = {"command": " ".join(sys.argv), "scene": str(a.scene), "views": views, "rows": rows,
           "machine": machine_info()}
    a.json.parent.mkdir(parents=True, exist_ok=True)
    a.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
