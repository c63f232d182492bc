"""Where Stage I's coverage misses (issue #13): which ground-truth strand points lie outside f_hair by
more than the coverage tolerance, and why.

For every GT strand point (every ``--spacing`` metres, a random subset of ``--max-points``) it records
whether it is covered (f_hair < 0 or within 2 mm of the f_hair mesh, as ``hairlib.coarse.evaluate``
scores it), its distance to the f_hair mesh, its position along its strand (0 root, 1 tip), and three
reasons a volume fit to the masks cannot cover it:

* ``outside_hull``: some view sees the point inside its frame where its person mask (hair or bust, the GT
  masks; the bust may hide hair) is below 0.5: the thin, anti-aliased fringe, which mask carving and
  L_mask make empty space;
* ``hair_mask_zero``: some view has a hair mask below 0.5 there (outside the hair's own hull, or hidden by
  the bust in that view; for comparison);
* ``in_bust``: inside the predicted bust (f_bust < 0), where L_head forbids hair;
* ``outside_box``: outside the exported grid box.

It also counts the empty voxels enclosed by f_hair and f_bust (``enclosed_empty_voxels``).

    .venv/bin/python benchmarks/coverage_diagnosis.py /work/run4/results/synth_curly_short \
        --json benchmarks/reports/coarse_study/coverage_diagnosis_curly.json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402


def strand_points(strands, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """(P, 3) points every ``spacing`` metres along every strand and (P,) arc-length fraction 0..1."""
    pts, frac = [], []
    for s in strands.split():
        s = np.asarray(s, np.float64)
        seg = np.linalg.norm(np.diff(s, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        if cum[-1] <= 0:
            continue
        a = np.arange(0.0, cum[-1], spacing)
        pts.append(np.stack([np.interp(a, cum, s[:, k]) for k in range(3)], 1))
        frac.append(a / cum[-1])
    return np.concatenate(pts), np.concatenate(frac)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("subject", type=Path, help="results/<subject> folder with scene/, coarse/")
    ap.add_argument("--spacing", type=float, default=2e-3)
    ap.add_argument("--max-points", type=int, default=200_000)
    ap.add_argument("--tol-mm", type=float, default=2.0)
    ap.add_argument("--json", type=Path, required=True)
    a = ap.parse_args()

    from hairlib.coarse.grids import load_grid
    from hairlib.io.images import read_mask
    from hairlib.io.scene import load_scene
    from hairlib.io.strands import read_strands
    from hairlib.surface.distance import MeshDistance
    from hairlib.surface.isosurface import sdf_mesh

    scene = load_scene(a.subject / "scene")
    hair = load_grid(a.subject / "coarse" / "hair_sdf.npz")
    bust = load_grid(a.subject / "coarse" / "bust_sdf.npz")
    P, t = strand_points(read_strands(scene.gt_strands), a.spacing)
    rng = np.random.default_rng(0)
    sub = rng.choice(len(P), min(a.max_points, len(P)), replace=False)
    P, t = P[sub], t[sub]
    X = torch.as_tensor(P, dtype=torch.float32)
    with torch.no_grad():
        f_h = hair.query(X).numpy()
        f_b = bust.query(X).numpy()
    dist = np.zeros(len(P))
    out = f_h >= 0
    dist[out] = MeshDistance(sdf_mesh(hair, 0.0, "hair"))(P[out])
    covered = ~out | (dist <= a.tol_mm * 1e-3)

    hull_miss = np.zeros(len(P), bool)
    hair_zero = np.zeros(len(P), bool)
    for cam, hp, bp in zip(scene.cameras, scene.hair_mask_paths, scene.bust_mask_paths):
        mh = read_mask(hp)
        mp = np.maximum(mh, read_mask(bp))
        uv, z = cam.project(P)
        c, r = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
        ok = (z > 0) & (c >= 0) & (r >= 0) & (c < mh.shape[1]) & (r < mh.shape[0])
        vp, vh = np.ones(len(P)), np.ones(len(P))
        vp[ok], vh[ok] = mp[r[ok], c[ok]], mh[r[ok], c[ok]]
        hull_miss |= ok & (vp < 0.5)
        hair_zero |= ok & (vh < 0.5)
    lo, hi = hair.bbox_min.numpy(), hair.bbox_max.numpy()
    box_miss = ((P < lo) | (P > hi)).any(1)
    in_bust = f_b < 0

    miss = ~covered
    n_miss = int(miss.sum())
    # empty space enclosed by hair and bust (a cavity a hole-filling clean-up would turn into hair)
    from scipy import ndimage

    hs = hair.sdf.numpy()
    with torch.no_grad():
        bs = bust.query(hair.coords().reshape(-1, 3)).numpy().reshape(hs.shape)
    occ = (hs < 0) | (bs < 0)
    cavity = int((ndimage.binary_fill_holes(occ) & ~occ).sum())

    def share(mask: np.ndarray) -> float:
        return round(float((mask & miss).sum()) / max(n_miss, 1), 4)

    bins = np.linspace(0, 1, 6)
    along = []
    for lo_t, hi_t in zip(bins[:-1], bins[1:]):
        sel = (t >= lo_t) & (t < hi_t if hi_t < 1 else t <= 1)
        along.append({"t": [round(float(lo_t), 1), round(float(hi_t), 1)], "points": int(sel.sum()),
                      "coverage": round(float(covered[sel].mean()), 4),
                      "share_of_misses": round(float((miss & sel).sum()) / max(n_miss, 1), 4)})
    d_miss = dist[miss] * 1e3
    res = {
        "subject": a.subject.name, "points": int(len(P)), "coverage": round(float(covered.mean()), 4),
        "misses": n_miss,
        "miss_distance_mm_quantiles": {q: round(float(np.quantile(d_miss, q)), 2) for q in (0.25, 0.5, 0.75, 0.9)}
        if n_miss else {},
        "share_of_misses": {"outside_hull": share(hull_miss), "hair_mask_zero": share(hair_zero),
                            "in_bust": share(in_bust), "outside_box": share(box_miss),
                            "none_of_these": share(~hull_miss & ~in_bust & ~box_miss)},
        "coverage_if_hull_misses_excused": round(float((covered | hull_miss).mean()), 4),
        "along_strand": along,
        "hair_voxels": int((hs < 0).sum()), "enclosed_empty_voxels": cavity,
        "voxel_mm": [round(float(v) * 1e3, 2) for v in hair.voxel_size],
        "command": " ".join(sys.argv), "machine": machine_info(),
    }
    write_json(a.json, res)
    print(res)


if __name__ == "__main__":
    main()
