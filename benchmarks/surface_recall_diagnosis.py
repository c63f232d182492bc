"""Why visible GT strand points miss Stage I's visible surface S (issue #13's surface recall).

    .venv/bin/python benchmarks/surface_recall_diagnosis.py results/<subject> OUT.json

The visible GT points are those ``coarse_metrics`` scores (``EvalSettings``' spacing, subsample and
first-layer visibility). A miss is one farther than 5 mm from S. For each miss: its distance to the
full f_hair mesh (is S's visibility cut the cause, or the volume?) and the sign of f_hair there (inside
the volume, i.e. the surface sits above it, or outside, i.e. a strand sticks out of the volume).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("subject_dir", type=Path, help="results/<subject> with coarse/, surface/, scene/")
    ap.add_argument("out", type=Path)
    a = ap.parse_args()

    import torch
    import trimesh

    from hairlib.coarse.evaluate import EvalSettings, first_layer_zbuffers, strand_points_tangents, visible_in_depth
    from hairlib.coarse.grids import load_grid
    from hairlib.io.scene import load_scene
    from hairlib.io.strands import read_strands
    from hairlib.surface.distance import MeshDistance
    from hairlib.surface.isosurface import sdf_mesh

    R = a.subject_dir
    st = EvalSettings()
    near = st.near_surface_mm * 1e-3
    scene = load_scene(R / "scene")
    strands = read_strands(scene.gt_strands)
    depths = [np.load(Path(scene.root) / "gt" / "depth" / f"{n}.npz")["depth"] for n in scene.names]
    P, _ = strand_points_tangents(strands, st.point_spacing)
    sub = np.random.default_rng(st.seed).choice(len(P), min(st.max_gt_points, len(P)), replace=False)
    Ps = P[sub]
    V = Ps[visible_in_depth(Ps, scene.cameras, first_layer_zbuffers(P, scene.cameras, depths), st.visible_tol)]
    S = trimesh.load(R / "surface" / "visible_hair.ply", process=False)
    grid = load_grid(R / "coarse" / "hair_sdf.npz")
    d_S, d_H = MeshDistance(S)(V), MeshDistance(sdf_mesh(grid, 0.0, "hair"))(V)
    f = grid.query(torch.as_tensor(V, dtype=torch.float32)).numpy().astype(np.float64)
    miss = d_S > near
    out = {
        "subject": R.name, "visible_gt_points": int(len(V)), "surface_recall": float(1 - miss.mean()),
        "recall_against_the_whole_f_hair_mesh": float((d_H <= near).mean()), "misses": int(miss.sum()),
        "misses_farther_than_5mm_from_f_hair_mesh": float((d_H[miss] > near).mean()),
        "misses_inside_f_hair": float((f[miss] < 0).mean()),
        "misses_outside_f_hair": float((f[miss] >= 0).mean()),
        "miss_f_hair_median_mm": float(np.median(f[miss]) * 1e3) if miss.any() else float("nan"),
        "miss_f_hair_quartiles_mm": [float(q * 1e3) for q in np.percentile(f[miss], [25, 75])] if miss.any() else [],
        "machine": machine_info(), "command": "python benchmarks/surface_recall_diagnosis.py " + " ".join(sys.argv[1:]),
    }
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps({k: v for k, v in out.items() if k != "machine"}, indent=1))


if __name__ == "__main__":
    main()
