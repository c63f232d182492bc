"""The fitted head mesh scored as if it were Stage I's bust (issue #13 reference row): the bust
Chamfer of ``head/head.obj`` against the GT bust, over the visible bust, by hairlib.coarse.evaluate's
own ``bust_chamfer_mm``. On our synthetic subjects the GT bust is a shape-perturbed copy of the
template the head fit uses, so this is what the prior alone gives there.

    .venv/bin/python benchmarks/head_as_bust.py /work/run2/results/synth_curly_short \
        /work/run2/results/synth_straight_medium --out benchmarks/reports/coarse_study/head_as_bust.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("subject_dirs", type=Path, nargs="+", help="results/<subject> folders (scene/, head/)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--samples", type=int, default=100000)
    a = ap.parse_args()

    from hairlib.coarse.evaluate import bust_chamfer_mm
    from hairlib.io.images import read_mask
    from hairlib.io.meshes import read_mesh
    from hairlib.io.scene import load_scene

    rows = []
    for R in a.subject_dirs:
        scene = load_scene(R / "scene")
        masks = [read_mask(p) for p in scene.bust_mask_paths]
        c, d = bust_chamfer_mm(read_mesh(R / "head" / "head.obj"), read_mesh(scene.gt_bust), scene.cameras, masks,
                               a.samples, 0)
        rows.append({"subject": R.name, "bust_chamfer_mm": round(c, 3), **{k: round(v, 3) if isinstance(v, float) else v
                                                                          for k, v in d.items()}})
        print(json.dumps(rows[-1]))
    write_json(a.out, {"rows": rows, "machine": machine_info(),
                       "command": "python benchmarks/head_as_bust.py " + " ".join(sys.argv[1:])})


if __name__ == "__main__":
    main()
