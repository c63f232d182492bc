"""How well can an orientation grid of a given voxel size represent a subject's GT strand directions?
(issue #13, "Orientation field": the floor under orient_median_deg that the grid resolution sets).

For each voxel size, the GT strand points (1 mm spacing) are binned into voxels; each voxel gets the
principal direction of its tangents' structure tensor (sum of t t^T: the best undirected mean); the
figure is the median undirected angle between each point's tangent and its voxel's direction, over
the points within 5 mm of the visible surface S (the points orient_median_deg is measured on) when
``--surface`` is given, else over all points. Nearest-voxel assignment: trilinear interpolation of the
same grid can only smooth further.

    .venv/bin/python benchmarks/orientation_resolution_floor.py /work/run2/results/synth_curly_short \
        --surface /work/run2/results/synth_curly_short/surface --voxels-mm 17 8.6 4.3 2 \
        --out benchmarks/reports/coarse_study/orientation_floor_curly.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402


def voxel_floor_deg(points: np.ndarray, tangents: np.ndarray, voxel: float, sel: np.ndarray) -> float:
    """Median undirected angle (deg) between ``tangents[sel]`` and their voxel's principal direction.

    Args:
        points, tangents: (N, 3) metres and unit vectors. voxel: edge length, metres. sel: (N,) bool.
    """
    key = np.floor((points - points.min(0)) / voxel).astype(np.int64)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    T = np.zeros((inv.max() + 1, 3, 3))
    np.add.at(T, inv, tangents[:, :, None] * tangents[:, None, :])
    _, vecs = np.linalg.eigh(T)
    principal = vecs[:, :, -1]  # eigenvector of the largest eigenvalue
    cos = np.abs(np.einsum("nc,nc->n", principal[inv[sel]], tangents[sel]))
    return float(np.degrees(np.median(np.arccos(np.clip(cos, 0.0, 1.0)))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("subject_dir", type=Path, help="results/<subject> (scene/gt/strands.*)")
    ap.add_argument("--surface", type=Path, default=None, help="results/<subject>/surface (points.npz)")
    ap.add_argument("--voxels-mm", type=float, nargs="+", default=[17.0, 8.6, 4.3, 2.0])
    ap.add_argument("--near-mm", type=float, default=5.0)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()

    from scipy.spatial import cKDTree

    from hairlib.coarse.evaluate import strand_points_tangents
    from hairlib.io.scene import load_scene
    from hairlib.io.strands import read_strands

    scene = load_scene(a.subject_dir / "scene")
    P, T = strand_points_tangents(read_strands(scene.gt_strands), 0.001)
    sel = np.ones(len(P), bool)
    if a.surface is not None:
        with np.load(a.surface / "points.npz") as z:
            S = np.asarray(z["points"], np.float64)
        d, _ = cKDTree(S).query(P, distance_upper_bound=a.near_mm * 1e-3 * 1.01)
        sel = d <= a.near_mm * 1e-3
    rows = [{"voxel_mm": v, "median_deg": round(voxel_floor_deg(P, T, v * 1e-3, sel), 2)} for v in a.voxels_mm]
    out = {"subject": a.subject_dir.name, "points": int(len(P)), "points_scored": int(sel.sum()),
           "near_surface_mm": a.near_mm if a.surface is not None else None, "rows": rows,
           "machine": machine_info(),
           "command": "python benchmarks/orientation_resolution_floor.py " + " ".join(sys.argv[1:])}
    write_json(a.out, out)
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
