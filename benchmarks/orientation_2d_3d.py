"""Stage I's beta against the per-view Gabor maps, in 2D and in 3D (issue #13's orientation target).

    .venv/bin/python benchmarks/orientation_2d_3d.py results/<subject> OUT.json

The issue compares ``orient_median_deg`` (3D: beta against the GT tangents near S) with
``gabor_median_deg`` (2D: each view's Gabor angle against the projected GT on hair pixels). Random
directions score 60 deg in 3D and 45 deg in 2D, so the two are not on one scale. This script adds
``orient_projected_median_deg``: beta projected into every view on the same pixels against the same
GT as the Gabor figure (``hairlib.coarse.evaluate.view_orientation_medians``), and the chance level of
each measure, computed on the same points and pixels with directions drawn at random (seeded).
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
    ap.add_argument("subject_dir", type=Path, help="results/<subject> with coarse/, surface/, scene/, orientation/")
    ap.add_argument("out", type=Path)
    a = ap.parse_args()

    import torch

    from hairlib.coarse.evaluate import (EvalSettings, orientation_median_deg, projected_beta_angles,
                                         strand_points_tangents, view_orientation_gt)
    from hairlib.preprocess.orientation import load_orientation, undirected_angle_error
    from hairlib.coarse.grids import SDFGrid, load_grid
    from hairlib.io.scene import load_scene
    from hairlib.io.strands import read_strands
    from hairlib.surface.distance import MeshDistance
    import trimesh

    R = a.subject_dir
    st = EvalSettings()
    scene = load_scene(R / "scene")
    strands = read_strands(scene.gt_strands)
    grid = load_grid(R / "coarse" / "hair_sdf.npz")
    # chance levels on the same support: beta replaced by seeded random unit vectors per voxel
    rng = np.random.default_rng(st.seed)
    v = rng.normal(size=tuple(grid.sdf.shape) + (3,))
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    rand = SDFGrid(grid.sdf, grid.bbox_min, grid.bbox_max, torch.as_tensor(v, dtype=torch.float32))

    # one pass over the views (the projected GT is the costly part), the three estimates on its pixels
    errs: dict[str, list[np.ndarray]] = {"gabor": [], "beta": [], "random": []}
    for i, gt, sel, depth in view_orientation_gt(scene, strands, st.mask_threshold):
        errs["gabor"].append(undirected_angle_error(
            load_orientation(R / "orientation" / f"{scene.names[i]}.npz").angle[sel], gt[sel]))
        r, c = np.nonzero(sel & np.isfinite(depth))
        for key, g in (("beta", grid), ("random", rand)):
            ang = projected_beta_angles(g, scene.cameras[i], r, c, depth)
            ok = np.isfinite(ang)
            errs[key].append(undirected_angle_error(ang[ok], gt[r[ok], c[ok]]))
    gabor, beta_2d, rand_2d = (float(np.degrees(np.median(np.concatenate(errs[k])))) for k in ("gabor", "beta", "random"))

    P, T = strand_points_tangents(strands, st.point_spacing)
    sub = rng.choice(len(P), min(st.max_gt_points, len(P)), replace=False)
    S = trimesh.load(R / "surface" / "visible_hair.ply", process=False)
    near = MeshDistance(S)(P[sub]) <= st.near_surface_mm * 1e-3
    out = {
        "subject": R.name,
        "orient_median_deg": orientation_median_deg(grid, P[sub][near], T[sub][near]),
        "orient_median_deg_random_field": orientation_median_deg(rand, P[sub][near], T[sub][near]),
        "orient_projected_median_deg": beta_2d,
        "orient_projected_median_deg_random_field": rand_2d,
        "gabor_median_deg": gabor,
        "machine": machine_info(),
        "command": "python benchmarks/orientation_2d_3d.py " + " ".join(sys.argv[1:]),
    }
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps({k: v for k, v in out.items() if k != "machine"}, indent=2))


if __name__ == "__main__":
    main()
