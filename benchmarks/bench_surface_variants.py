"""Why the visible-surface rule loses surface, measured: surface recall / precision of each variant of
the rule (``hairlib.surface``) on the GT oracle's grids, one row per (oracle radius, variant).

    .venv/bin/python benchmarks/bench_surface.py --scene /tmp/vs/synth1 --head /tmp/vs/head --work /tmp/vs/bench
    .venv/bin/python benchmarks/bench_surface.py --scene /tmp/vs/synth1 --head /tmp/vs/head --work /tmp/vs/bench \
        --reuse --strand-radius-mm 2
    .venv/bin/python benchmarks/bench_surface_variants.py --scene /tmp/vs/synth1 --head /tmp/vs/head \
        --coarse r4mm=/tmp/vs/bench/coarse --coarse r2mm=/tmp/vs/bench/coarse_r2mm \
        --json benchmarks/reports/surface_visibility.json --md benchmarks/reports/surface_visibility.md

(the first two commands build the oracle grids, 4 mm tubes and the same distance field shifted to
2 mm.) Figures, all from ``hairlib.coarse.evaluate`` with its default :class:`EvalSettings`
(the same seeded 200k GT strand points as the coarse_metrics rule):

* ``recall``: share of the first-layer-visible GT strand points (``visible_tol``, module docstring
  of ``hairlib.coarse.evaluate``) within 5 mm of S; ``recall_2tol``: the same with twice ``visible_tol``;
  ``recall_depthmap``: the same over the points
  the GT depth maps alone call visible (``depth_tol``), the figure used before;
* ``precision``: share of S's samples within 5 mm of a GT strand point; ``precision_visible``: within
  5 mm of a first-layer-visible GT strand point (all densified points), which, unlike ``precision``,
  falls when S takes in hidden surface (inner layers), so loosening the visibility test cannot
  buy recall unseen;
* the row ``marching cubes (all)`` is the whole hair mesh, the ceiling any selection of its faces
  can reach; it also gives the grid's ``coverage`` (``hairlib.coarse.evaluate``: share of GT strand
  points inside f_hair or within 2 mm of its surface, on 20k of the points), what a thinner oracle
  tube costs.

Every variant is the preview profile (``hairlib.surface.config``) with the overrides named in its
row; the pieces of the rule: ``min_views`` (a vertex is kept when seen in MORE than this many of the
16 training + 3 top views), ``keep_faces`` (a face is kept with all / any of its vertices kept),
``occlusion_eps`` (voxels of the hair grid a ray's first hit may lie before the vertex), ``remesh``
(vertex clustering to ``target_vertices``, or none). Wall seconds per row on a shared 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402

#: the generated table's markers in the --md report (text outside them is kept)
BEGIN, END = "<!-- bench_surface_variants:begin -->", "<!-- bench_surface_variants:end -->"
#: the rule as it was (the official code's > 2 views, all three vertices, 0.5 voxel, 10k-vertex clustering)
OLD = {"min_views": 2, "keep_faces": "all", "occlusion_eps": 0.5, "remesh": "cluster"}
VARIANTS: list[tuple[str, dict]] = [
    ("old preview (official: >2 views, all, eps 0.5, cluster 10k)", OLD),
    ("old, remesh none", {**OLD, "remesh": "none"}),
    ("old, min_views 0 (>= 1 view), remesh none", {**OLD, "min_views": 0, "remesh": "none"}),
    ("old, min_views 0, keep any, remesh none", {**OLD, "min_views": 0, "keep_faces": "any", "remesh": "none"}),
    ("old, eps 2, remesh none", {**OLD, "occlusion_eps": 2.0, "remesh": "none"}),
    ("new preview: min_views 0, any, eps 1, none", {}),
    ("min_views 0, any, eps 2, none", {"min_views": 0, "keep_faces": "any", "occlusion_eps": 2.0, "remesh": "none"}),
    ("min_views 0, any, eps 1, cluster 10k", {"min_views": 0, "keep_faces": "any", "occlusion_eps": 1.0,
                                              "remesh": "cluster"}),
    ("min_views 0, any, eps 1, cluster 40k", {"min_views": 0, "keep_faces": "any", "occlusion_eps": 1.0,
                                              "remesh": "cluster", "target_vertices": 40_000}),
    ("min_views 2, any, eps 1, none", {"min_views": 2, "keep_faces": "any", "occlusion_eps": 1.0, "remesh": "none"}),
    ("min_views 0, any, eps 1.5, none", {"min_views": 0, "keep_faces": "any", "occlusion_eps": 1.5, "remesh": "none"}),
]


def main(argv: list[str] | None = None) -> dict:
    import numpy as np
    import trimesh
    from scipy.spatial import cKDTree

    from hairlib.coarse.evaluate import (EvalSettings, coverage, first_layer_zbuffers, strand_points_tangents,
                                         surface_recall_precision, visible_in_depth)
    from hairlib.coarse.grids import load_grid
    from hairlib.geometry.rays import bounding_sphere
    from hairlib.io.scene import load_scene
    from hairlib.io.strands import read_strands
    from hairlib.surface.config import PROFILES
    from hairlib.surface.extract import head_axes, visible_surface
    from hairlib.surface.isosurface import sdf_mesh, voxel_size
    from hairlib.surface.remesh import sample_points
    from hairlib.surface.visibility import top_cameras

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", type=Path, required=True, help="synthetic scene folder (hairlib synth)")
    ap.add_argument("--head", type=Path, required=True, help="its head fit folder (hairlib fit-head)")
    ap.add_argument("--coarse", action="append", required=True, metavar="LABEL=DIR",
                    help="an oracle coarse folder (hair_sdf.npz, bust_sdf.npz) and its row label; repeatable")
    ap.add_argument("--only", default=None, help="comma-separated variant indices (default: all)")
    ap.add_argument("--radius-mm", action="append", type=float, default=[],
                    help="also score the oracle of this strand radius: the first --coarse folder's f_hair "
                         "shifted by (its config.json strand_radius - R), the same distance field (so that "
                         "folder must be an oracle as built, not one bench_surface.py shifted); rows "
                         "'marching cubes (all)' and the new preview only; repeatable")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--md", type=Path, default=None)
    args = ap.parse_args(argv)
    st = EvalSettings()
    tol = st.near_surface_mm * 1e-3
    t0 = time.perf_counter()
    scene = load_scene(args.scene)
    P, _ = strand_points_tangents(read_strands(scene.gt_strands), st.point_spacing)
    Ps = P[np.random.default_rng(st.seed).choice(len(P), min(st.max_gt_points, len(P)), replace=False)]
    depths = [np.load(Path(scene.root) / "gt" / "depth" / f"{n}.npz")["depth"] for n in scene.names]
    zbs = first_layer_zbuffers(P, scene.cameras, depths)
    vis = visible_in_depth(Ps, scene.cameras, zbs, st.visible_tol)
    vis_d = visible_in_depth(Ps, scene.cameras, depths, st.depth_tol)
    vis_2 = visible_in_depth(Ps, scene.cameras, zbs, 2 * st.visible_tol)
    tree = cKDTree(P)
    vis_tree = cKDTree(P[visible_in_depth(P, scene.cameras, zbs, st.visible_tol)])
    base = PROFILES["preview"]
    centre, radius = bounding_sphere(scene.scale_mat)
    centre = centre.double().numpy()
    up, fwd = head_axes(args.head)
    cams = list(scene.cameras) + top_cameras(centre, radius, up, fwd, base.top_elevations_deg[:base.top_cameras],
                                             base.top_distance, base.top_image_size)
    res: dict = {"command": "python benchmarks/bench_surface_variants.py "
                            + " ".join(argv if argv is not None else sys.argv[1:]),
                 "scene": str(args.scene), "gt_points": int(len(Ps)), "gt_points_visible": int(vis.sum()),
                 "gt_points_visible_depthmap": int(vis_d.sum()),
                 "eval_settings": {k: getattr(st, k) for k in st.__dataclass_fields__},
                 "setup_s": round(time.perf_counter() - t0, 1), "rows": []}
    only = None if args.only is None else {int(i) for i in args.only.split(",")}

    def score(S: trimesh.Trimesh, pts: np.ndarray) -> dict:
        r, p, _ = surface_recall_precision(S, pts, Ps, vis, tree, tol)
        rd, _, _ = surface_recall_precision(S, pts, Ps, vis_d, tree, tol)
        r2, _, _ = surface_recall_precision(S, pts, Ps, vis_2, tree, tol)
        dv, _ = vis_tree.query(np.asarray(pts, np.float64), distance_upper_bound=tol * 1.01)
        return {"recall": r, "recall_2tol": r2, "recall_depthmap": rd, "precision": p, "precision_visible": float((dv <= tol).mean()),
                "S_vertices": int(len(S.vertices)), "S_area_m2": float(S.area)}

    jobs = []
    for spec in args.coarse:
        label, _, d = spec.partition("=")
        if not d:
            raise ValueError(f"--coarse {spec!r}: expected LABEL=DIR")
        jobs.append((label, Path(d), 0.0, only))
    if args.radius_mm:
        cfg_file = jobs[0][1] / "config.json"
        r0 = json.loads(cfg_file.read_text()).get("strand_radius") if cfg_file.is_file() else None
        if r0 is None:
            raise ValueError(f"{cfg_file}: no 'strand_radius' (an oracle coarse folder is needed for --radius-mm)")
        new_preview = [i for i, (n, _) in enumerate(VARIANTS) if n.startswith("new preview")]
        jobs += [(f"r{r:g}mm (shifted)", jobs[0][1], float(r0) - r * 1e-3, set(new_preview)) for r in args.radius_mm]
    for label, d, shift, only in jobs:
        g, b = load_grid(d / "hair_sdf.npz"), load_grid(d / "bust_sdf.npz")
        if shift:
            import torch

            from hairlib.coarse.grids import SDFGrid

            g = SDFGrid(g.sdf + torch.tensor(shift, dtype=g.sdf.dtype), g.bbox_min, g.bbox_max, g.orientation)
        hair, bust = sdf_mesh(g, base.level, "hair"), sdf_mesh(b, base.level, "bust")
        vox = voxel_size(g)
        t = time.perf_counter()
        pts, _ = sample_points(hair, base.num_points, base.seed)
        cov = coverage(g, hair, Ps[:20_000], st.coverage_mm * 1e-3)
        row = {"oracle": label, "variant": "marching cubes (all)", **score(hair, pts), "coverage": cov,
               "wall_s": round(time.perf_counter() - t, 1)}
        res["rows"].append(row)
        print(json.dumps(row), flush=True)
        for i, (name, over) in enumerate(VARIANTS):
            if only is not None and i not in only:
                continue
            cfg = replace(base, **over)
            cfg.validate()
            t = time.perf_counter()
            vs = visible_surface(hair, bust, cams, cfg, cfg.occlusion_eps * vox)
            row = {"oracle": label, "variant": name, "overrides": over, **score(vs.mesh, vs.points),
                   "kept_vertices": vs.stats["kept_vertices"], "wall_s": round(time.perf_counter() - t, 1)}
            res["rows"].append(row)
            print(json.dumps(row), flush=True)
    res["machine"] = machine_info()
    if args.md is not None:
        cols = ("oracle", "variant", "recall", "recall_2tol", "recall_depthmap", "precision", "precision_visible", "S_vertices",
                "S_area_m2", "coverage")
        lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        for r in res["rows"]:
            lines.append("| " + " | ".join(f"{r[c]:.3f}" if isinstance(r.get(c), float) else str(r.get(c, "")) for c in cols)
                         + " |")
        table = "\n".join(lines)
        res["table_md"] = table
        block = (f"{BEGIN}\n\nGenerated by `{res['command']}` ({res['gt_points_visible']} of {res['gt_points']} GT "
                 f"points first-layer visible, {res['gt_points_visible_depthmap']} by the depth maps alone; "
                 f"load {res['machine']['load_avg_1min']:.1f}):\n\n{table}\n\n{END}")
        old = args.md.read_text() if args.md.is_file() else ""
        if BEGIN in old and END in old:
            text = old[:old.index(BEGIN)] + block + old[old.index(END) + len(END):]
        else:
            text = f"# Visible surface variants\n\n{block}\n"
        args.md.parent.mkdir(parents=True, exist_ok=True)
        args.md.write_text(text)
    return write_json(args.json, res)


if __name__ == "__main__":
    main()
