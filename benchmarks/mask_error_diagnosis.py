"""Where Stage I's held-out hair and bust masks go wrong (issue #13): the meshes' first-hit masks
(as ``coarse_metrics`` renders them, from ``hair_sdf.npz`` / ``bust_sdf.npz``) against the GT masks,
each wrong pixel sorted by what the other side shows there.

    .venv/bin/python benchmarks/mask_error_diagnosis.py COARSE_DIR SCENE_DIR OUT.json [--views 2 10] [--png-dir DIR]

Counts (pixels, views pooled): ``bust_tp``; ``bust_fn_pred_hair`` (GT bust, predicted hair),
``bust_fn_pred_bg``; ``bust_fp_gt_hair`` (predicted bust, GT hair and not GT bust: the GT masks overlap on thin strands), ``bust_fp_gt_bg``; and the same for
the hair. ``--png-dir`` writes one image per view: grey bust right, red GT bust predicted hair, yellow GT
bust predicted background, blue predicted bust on GT hair, green predicted bust on GT background.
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
    ap.add_argument("coarse_dir", type=Path)
    ap.add_argument("scene_dir", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--views", type=int, nargs="+", default=[2, 10])
    ap.add_argument("--png-dir", type=Path, default=None)
    a = ap.parse_args()

    from hairlib.coarse.grids import load_grid
    from hairlib.io.images import read_mask, write_image
    from hairlib.io.scene import load_scene
    from hairlib.surface.isosurface import join_meshes, sdf_mesh
    from hairlib.surface.visibility import render_first_hit

    scene = load_scene(a.scene_dir)
    hair = sdf_mesh(load_grid(a.coarse_dir / "hair_sdf.npz"), 0.0, "hair")
    bust = sdf_mesh(load_grid(a.coarse_dir / "bust_sdf.npz"), 0.0, "bust")
    joined, nh = join_meshes(hair, bust)
    tot: dict[str, int] = {}
    for i in a.views:
        face, _ = render_first_hit(joined, scene.cameras[i])
        ph, pb = (face >= 0) & (face < nh), face >= nh
        gh = read_mask(scene.hair_mask_paths[i]) >= 0.5
        gb = read_mask(scene.bust_mask_paths[i]) >= 0.5
        counts = {"bust_tp": pb & gb, "bust_fn_pred_hair": gb & ph, "bust_fn_pred_bg": gb & ~ph & ~pb,
                  "bust_fp_gt_hair": pb & gh & ~gb, "bust_fp_gt_bg": pb & ~gh & ~gb,
                  "hair_tp": ph & gh, "hair_fn_pred_bust": gh & pb, "hair_fn_pred_bg": gh & ~ph & ~pb,
                  "hair_fp_gt_bust": ph & gb & ~gh, "hair_fp_gt_bg": ph & ~gh & ~gb}
        for k, m in counts.items():
            tot[k] = tot.get(k, 0) + int(m.sum())
        if a.png_dir is not None:
            img = np.zeros(gb.shape + (3,), np.uint8)
            img[counts["bust_tp"]] = (200, 200, 200)
            img[counts["bust_fn_pred_hair"]] = (255, 0, 0)
            img[counts["bust_fn_pred_bg"]] = (255, 255, 0)
            img[counts["bust_fp_gt_hair"]] = (0, 0, 255)
            img[counts["bust_fp_gt_bg"]] = (0, 255, 0)
            write_image(a.png_dir / f"mask_errors_{scene.names[i]}.png", img)
    for part in ("bust", "hair"):
        wrong = sum(v for k, v in tot.items() if k.startswith(part) and not k.endswith("_tp"))
        tot[f"{part}_iou"] = tot[f"{part}_tp"] / max(tot[f"{part}_tp"] + wrong, 1)
    report = {"coarse_dir": str(a.coarse_dir), "views": [scene.names[i] for i in a.views], "pixels": tot,
              "machine": machine_info(), "command": "python benchmarks/mask_error_diagnosis.py " + " ".join(sys.argv[1:])}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(tot))


if __name__ == "__main__":
    main()
