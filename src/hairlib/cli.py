"""The ``hairlib`` command: what a user does by hand, each subcommand with ``--help``.

    hairlib synth OUT --style curly --length long --views 16 --size 256 --seed 0 [--layout h3ds]
    hairlib metrics PRED GT [--csv OUT]
    hairlib convert IN OUT
    hairlib info PATH
    hairlib orient IMAGE OUT.png|OUT.npz [--mask M]
    hairlib masks SCENE OUT [--backend provided|learned|portrait]
    hairlib landmarks SCENE OUT [--backend synthetic|provided|mediapipe]
    hairlib fit-head SCENE LANDMARKS OUT [--model template|generic_model.pkl]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from . import __version__


def _cmd_synth(a: argparse.Namespace) -> int:
    from .pipeline.scene import synthetic_subject
    from .profiles import stage_config

    cfg = stage_config("synthetic", a.profile, {
        "num_views": a.views, "width": a.width or a.size, "height": a.height or a.size,
        "num_strands": a.strands, "spp": a.spp, "style": a.style, "length": a.length, "parting": a.parting,
        "seed": a.seed, "layout": a.rig, "hair_color": a.hair_color})
    out = synthetic_subject(a.out, cfg, layout=a.layout)
    print(f"wrote {a.layout} folder {out}")
    return 0


def _cmd_metrics(a: argparse.Namespace) -> int:
    import tempfile

    from .metrics.tables import paper_table, to_markdown
    from .pipeline.evaluate import evaluate

    settings: dict = {"max_strands": a.max_strands, "num_points": a.points}
    if a.thresholds:
        settings["thresholds"] = [tuple(map(float, t.split("/"))) for t in a.thresholds.split(",")]
    with tempfile.TemporaryDirectory() as d:
        df = evaluate(a.pred, a.gt, a.subject, a.method, a.csv or Path(d) / "metrics.csv", settings)
    print(to_markdown(paper_table(df)))
    row = df.iloc[0]
    print(f"\nChamfer: pred->gt {row.chamfer_pred_to_gt_mm:.3f} mm, gt->pred {row.chamfer_gt_to_pred_mm:.3f} mm, "
          f"two-way {row.chamfer_mm:.3f} mm")
    return 0


def _cmd_convert(a: argparse.Namespace) -> int:
    from .io.strands import read_strands, write_strands
    from .io.strandset import StrandSet, resample_strands

    s = read_strands(a.input)
    if a.scale != 1.0:
        s = StrandSet(s.points * a.scale, s.counts, None if s.thickness is None else s.thickness * a.scale,
                      s.transparency, s.colors, s.info)
    if a.points:
        s = resample_strands(s, a.points)
    write_strands(a.output, s)
    print(f"{a.input} -> {a.output}: {s.num_strands} strands, {len(s.points)} points")
    return 0


def _cmd_info(a: argparse.Namespace) -> int:
    p = Path(a.path)
    if p.is_dir():
        from .io.scene import describe_scene, load_scene

        if (p / "cameras.npz").is_file() and (p / "images").is_dir():
            info = describe_scene(load_scene(p))
        elif (p / "image").is_dir():
            from .io.h3ds import load_h3ds

            info = describe_scene(load_h3ds(p))
            info["layout"] = "h3ds"
        else:
            raise ValueError(f"{p}: neither a hairlib scene folder (images/, cameras.npz) nor an H3DS folder (image/)")
    else:
        from .io.strands import describe_strands, read_strands

        info = describe_strands(read_strands(p))
    print(json.dumps(info, indent=2, default=str))
    return 0


def _cmd_orient(a: argparse.Namespace) -> int:
    from .io.images import read_image, read_mask, write_image
    from .preprocess.orientation import orientation_map, orientation_preview, save_orientation

    image = read_image(a.image)
    mask = read_mask(a.mask) if a.mask else None
    omap = orientation_map(image, mask=mask)
    out = Path(a.out)
    if out.suffix == ".npz":
        save_orientation(out, omap)
    else:
        write_image(out, orientation_preview(omap, mask))
    print(f"orientation of {a.image} ({image.shape[1]}x{image.shape[0]}) -> {out}")
    return 0


def _cmd_masks(a: argparse.Namespace) -> int:
    from .pipeline.preprocess import masks

    masks(a.scene, a.out, {"backend": a.backend}, segnet=a.model, device=a.device,
          venv=a.mp_venv if a.backend == "portrait" else None)
    print(f"masks written to {a.out}")
    return 0


def _cmd_landmarks(a: argparse.Namespace) -> int:
    from .pipeline.preprocess import landmarks

    cfg = {"backend": a.backend, "noise_px": a.noise_px, "path": None if a.path is None else str(a.path)}
    landmarks(a.scene, a.out, cfg, venv=a.venv)
    print(f"landmarks written to {a.out}")
    return 0


def _cmd_fit_head(a: argparse.Namespace) -> int:
    from .pipeline.preprocess import head_fit

    if a.silhouette and a.masks is None:
        raise SystemExit("hairlib fit-head: --silhouette needs --masks DIR (the folder written by 'hairlib masks')")
    head_fit(a.scene, a.landmarks, a.out, {"model": a.model, "silhouette": a.silhouette}, masks_dir=a.masks,
             device=a.device)
    print(f"head fit written to {a.out} (fit.json, head.obj, scalp.obj, preview.png)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="hairlib", description="Strand-based hair reconstruction tools (Neural Haircut).")
    ap.add_argument("--version", action="version", version=f"hairlib {__version__}")
    ap.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = ap.add_subparsers(dest="command", required=True)

    s = sub.add_parser("synth", help="generate a synthetic subject with ground truth")
    s.add_argument("out", type=Path, help="output folder (replaced when complete)")
    s.add_argument("--style", choices=["straight", "wavy", "curly"], default="straight")
    s.add_argument("--length", choices=["short", "medium", "long"], default="medium")
    s.add_argument("--parting", choices=["none", "center", "left", "right"], default="left")
    s.add_argument("--views", type=int, default=None, help="number of views (default: from --profile)")
    s.add_argument("--size", type=int, default=None, help="square image size in px (64..2048)")
    s.add_argument("--width", type=int, default=None, help="image width (overrides --size)")
    s.add_argument("--height", type=int, default=None, help="image height (overrides --size)")
    s.add_argument("--strands", type=int, default=None, help="number of ground-truth strands (1k..50k)")
    s.add_argument("--spp", type=int, default=None, help="samples per pixel")
    s.add_argument("--rig", choices=["mixed", "ring", "elevated", "top"], default="mixed")
    s.add_argument("--hair-color", choices=["black", "brown", "blonde", "red"], default="brown")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--layout", choices=["scene", "h3ds"], default="scene")
    s.add_argument("--profile", choices=["test", "preview", "paper"], default="preview",
                   help="sizes used for options not given")
    s.set_defaults(func=_cmd_synth)

    m = sub.add_parser("metrics", help="strand precision/recall/F-score and Chamfer of PRED against GT")
    m.add_argument("pred", type=Path, help="predicted strands (any supported format)")
    m.add_argument("gt", type=Path, help="ground-truth strands, or a scene folder with gt/strands.*")
    m.add_argument("--csv", type=Path, default=None, help="write the tidy table here")
    m.add_argument("--subject", default="subject")
    m.add_argument("--method", default="method")
    m.add_argument("--points", type=int, default=100, help="points per strand after resampling")
    m.add_argument("--max-strands", type=int, default=50000, help="seeded subset above this many strands a side")
    m.add_argument("--thresholds", default=None, help="e.g. '2/20,3/30,4/40' (mm/deg)")
    m.set_defaults(func=_cmd_metrics)

    c = sub.add_parser("convert", help="convert strands between formats, chosen by extension")
    c.add_argument("input", type=Path)
    c.add_argument("output", type=Path, help=".hair .data .ply .npz .obj .usd .usda .usdc")
    c.add_argument("--points", type=int, default=None, help="arc-length resample to this many points per strand")
    c.add_argument("--scale", type=float, default=1.0,
                   help="multiply coordinates (and thickness), e.g. 0.01 for a model in centimetres")
    c.set_defaults(func=_cmd_convert)

    o = sub.add_parser("orient", help="Gabor orientation map of one image (colour-wheel PNG, or .npz)")
    o.add_argument("image", type=Path)
    o.add_argument("out", type=Path, help=".png preview, or .npz with angle, variance, confidence")
    o.add_argument("--mask", type=Path, default=None, help="hair mask: preview black outside it")
    o.set_defaults(func=_cmd_orient)

    k = sub.add_parser("masks", help="hair / bust / person masks of a scene folder")
    k.add_argument("scene", type=Path)
    k.add_argument("out", type=Path)
    k.add_argument("--backend", choices=["provided", "learned", "portrait"], default="provided")
    k.add_argument("--model", type=Path, default=None, help="segnet.pt for the learned and portrait backends")
    k.add_argument("--mp-venv", default=None, help="portrait backend: the MediaPipe venv (default .venv-mediapipe)")
    k.add_argument("--device", default="auto")
    k.set_defaults(func=_cmd_masks)

    lm = sub.add_parser("landmarks", help="68-point facial landmarks of a scene folder")
    lm.add_argument("scene", type=Path)
    lm.add_argument("out", type=Path)
    lm.add_argument("--backend", choices=["synthetic", "provided", "mediapipe"], default="synthetic")
    lm.add_argument("--path", type=Path, default=None, help="folder of NNN.txt / NNN.npy (provided)")
    lm.add_argument("--noise-px", type=float, default=2.0, help="pixel noise (synthetic)")
    lm.add_argument("--venv", type=Path, default=None, help="the mediapipe venv (mediapipe)")
    lm.set_defaults(func=_cmd_landmarks)

    f = sub.add_parser("fit-head", help="fit the FLAME-layout head model to a scene's landmarks")
    f.add_argument("scene", type=Path)
    f.add_argument("landmarks", type=Path, help="folder written by 'hairlib landmarks'")
    f.add_argument("out", type=Path)
    f.add_argument("--model", default="template", help="'template' or a FLAME generic_model.pkl / .npz")
    f.add_argument("--silhouette", action="store_true", help="add the bust-mask silhouette term (needs --masks)")
    f.add_argument("--masks", type=Path, default=None, help="folder written by 'hairlib masks' (bust/, person/)")
    f.add_argument("--device", default="auto")
    f.set_defaults(func=_cmd_fit_head)

    i = sub.add_parser("info", help="describe a strands file or a scene folder")
    i.add_argument("path", type=Path)
    i.set_defaults(func=_cmd_info)
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if a.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    try:
        return int(a.func(a))
    except (ValueError, FileNotFoundError, NotImplementedError) as e:
        print(f"hairlib {a.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
