"""Masks on a real photo against hand-drawn labels: the ``portrait`` backend on ``skimage.data.astronaut()``.

    .venv/bin/python benchmarks/bench_masks_real.py --model results/models/segnet.pt \
        --out benchmarks/reports/masks          # needs .venv-mediapipe (make mediapipe-venv)

Labels: ``benchmarks/labels/astronaut_{hair,person}.json`` (polygons drawn by eye; how, in the
README beside them). Reported: hair IoU, precision, recall and person IoU of the portrait
backend (targets: hair IoU >= 0.8, person IoU >= 0.9), and, to show where errors come from,
the same for its parts: the network alone (the ``learned`` backend), the person sources
(selfie / pose / max), the hair label's share inside the head region and the person mask
(the recall ceiling the restriction leaves), the colour model without the network (seeds from
the crown only) and without the colour model (network inside the region). Writes
``astronaut_portrait.{md,json}`` and ``astronaut_portrait.png`` = [photo | portrait masks
(hair red, bust green) with the label outlines (hair yellow, person cyan) | network hair
probability].
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
from _report import machine_info, write_json  # noqa: E402

LABELS = ROOT / "labels"


def label_mask(name: str, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) bool: the polygon of ``labels/astronaut_<name>.json`` filled (cv2.fillPoly)."""
    d = json.loads((LABELS / f"astronaut_{name}.json").read_text())
    if tuple(d["size_hw"]) != tuple(shape):
        raise ValueError(f"{LABELS}/astronaut_{name}.json: label is for {d['size_hw']}, image is {shape}")
    m = np.zeros(shape, np.uint8)
    cv2.fillPoly(m, [np.asarray(d["polygon"], np.int32).reshape(-1, 1, 2)], 1)
    return m.astype(bool)


def scores(pred: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """IoU, precision, recall of boolean masks."""
    tp = float((pred & truth).sum())
    return {"iou": tp / max(float((pred | truth).sum()), 1.0), "precision": tp / max(float(pred.sum()), 1.0),
            "recall": tp / max(float(truth.sum()), 1.0), "pixels": int(pred.sum())}


def _outline(img: np.ndarray, mask: np.ndarray, colour: tuple[int, int, int]) -> None:
    cs, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(img, cs, -1, colour, 1)


def main(argv: list[str] | None = None) -> dict:
    import skimage.data
    import torch

    from hairlib.io.images import write_image
    from hairlib.preprocess.masks import overlay, postprocess_masks
    from hairlib.preprocess.masks_portrait import PortraitBackend, PortraitConfig, portrait_probs
    from hairlib.preprocess.portrait_refine import face_geometry, face_regions, head_region, refine_hair

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", type=Path, required=True, help="a trained segnet.pt")
    ap.add_argument("--venv", default=None, help="the MediaPipe venv (default .venv-mediapipe)")
    ap.add_argument("--person-source", default=None, choices=["selfie", "pose", "max"])
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "masks")
    ap.add_argument("--scene", type=Path, default=None,
                    help="instead of the astronaut: every view of a scene folder with masks/hair and masks/person or "
                         "masks/bust (a synthetic render), scored against those masks -> portrait_<scene name>.{md,json}")
    args = ap.parse_args(argv)
    if args.scene is not None:
        return scene_main(args, argv)
    torch.set_num_threads(1)
    img = skimage.data.astronaut()
    shape = img.shape[:2]
    hair_t, person_t = label_mask("hair", shape), label_mask("person", shape)
    cfg = PortraitConfig() if args.person_source is None else PortraitConfig(person_source=args.person_source)
    with tempfile.TemporaryDirectory() as td:
        (Path(td) / "images").mkdir()
        write_image(Path(td) / "images" / "000.png", img)
        t0 = time.perf_counter()
        be = PortraitBackend(td, args.model, venv=args.venv, config=cfg)
        worker_s = time.perf_counter() - t0
    cues = be.cues["000"]
    t1 = time.perf_counter()
    hair_p, person_p = be.predict(img, "000")
    m = postprocess_masks(hair_p, person_p)
    view_s = time.perf_counter() - t1
    net_hair, net_person = be.net.predict(img, "000")
    net = postprocess_masks(net_hair, net_person)
    res: dict = {"image": "skimage.data.astronaut()", "model": str(args.model), "config": dataclasses.asdict(cfg),
                 "mediapipe": be.mediapipe_version, "record": be.records["000"], "worker_wall_s": worker_s,
                 "view_wall_s": view_s,
                 "portrait": {"hair": scores(m.hair, hair_t), "person": scores(m.person, person_t)},
                 "learned_alone": {"hair": scores(net.hair, hair_t), "person": scores(net.person, person_t)},
                 "targets": {"hair_iou": 0.8, "person_iou": 0.9}}
    res["person_sources"] = {s: scores(cues.person_prob(s) > 0.5, person_t) for s in ("selfie", "pose", "max")}
    if cues.points is not None:
        geo = face_geometry(cues.points, cues.contours)
        core, forehead = face_regions(shape, cues.points, cues.contours, geo)
        region = head_region(shape, geo, cues.pose, cfg.refine)
        person = cues.person_prob(cfg.person_source) > cfg.refine.person_threshold
        allowed = person & region & ~core
        res["ceiling"] = {"hair_label_in_region": float((hair_t & region).sum() / hair_t.sum()),
                          "hair_label_in_person": float((hair_t & person).sum() / hair_t.sum()),
                          "hair_label_in_allowed": float((hair_t & allowed).sum() / hair_t.sum()),
                          "hair_label_on_face_core": float((hair_t & core).sum() / hair_t.sum()),
                          "allowed_iou_if_all_hair": scores(allowed, hair_t)["iou"]}
        variants = {"colour_model_without_network": (np.zeros(shape, np.float32), cfg.refine),
                    "network_without_colour_model": (net_hair, dataclasses.replace(cfg.refine, grabcut_iters=0,
                                                                                      guided_radius=0)),
                    "binary_cut_without_guided_filter": (net_hair, dataclasses.replace(cfg.refine, guided_radius=0))}
        res["variants"] = {}
        for name, (hp, rc) in variants.items():
            soft, _ = refine_hair(img, person, hp, core, forehead, region, geo, rc)
            res["variants"][name] = scores(postprocess_masks(soft, np.maximum(person, soft)).hair, hair_t)
        for s in ("selfie", "pose"):
            h2, p2, _ = portrait_probs(img, cues, net_hair, dataclasses.replace(cfg, person_source=s), "000")
            mm = postprocess_masks(h2, p2)
            res["variants"][f"person_source_{s}"] = {"hair": scores(mm.hair, hair_t), "person": scores(mm.person, person_t)}
    res["machine"] = machine_info(torch=torch.__version__, opencv=cv2.__version__)
    args.out.mkdir(parents=True, exist_ok=True)
    ov = overlay(img, m.hair.astype(np.float32), m.bust.astype(np.float32))
    _outline(ov, hair_t, (255, 255, 0))
    _outline(ov, person_t, (0, 255, 255))
    prob = np.repeat(np.round(np.clip(net_hair, 0, 1) * 255).astype(np.uint8)[..., None], 3, 2)
    write_image(args.out / "astronaut_portrait.png", np.concatenate([img, ov, prob], 1))
    write_json(args.out / "astronaut_portrait.json", res)
    (args.out / "astronaut_portrait.md").write_text(_markdown(res, argv))
    print(json.dumps({k: res[k] for k in ("portrait", "learned_alone")}, indent=1))
    return res


def scene_main(args, argv) -> dict:
    """The portrait and learned backends on every view of ``args.scene`` against its own masks."""
    import torch

    from hairlib.io.images import read_image, read_mask
    from hairlib.preprocess.masks import list_view_images, postprocess_masks
    from hairlib.preprocess.masks_portrait import PortraitBackend, PortraitConfig

    torch.set_num_threads(1)
    cfg = PortraitConfig() if args.person_source is None else PortraitConfig(person_source=args.person_source)
    be = PortraitBackend(args.scene, args.model, venv=args.venv, config=cfg)
    md = args.scene / "masks"
    rows = {}
    for name, path in list_view_images(args.scene):
        img = read_image(path)
        hair_t = read_mask(md / "hair" / f"{name}.png") > 0.5
        pdir = md / "person" if (md / "person").is_dir() else md / "bust"
        person_t = (read_mask(pdir / f"{name}.png") > 0.5) | hair_t
        m = postprocess_masks(*be.predict(img, name))
        n = postprocess_masks(*be.net.predict(img, name))
        rows[name] = {"face": be.records[name]["face"], "portrait_hair": scores(m.hair, hair_t),
                      "portrait_person": scores(m.person, person_t), "learned_hair": scores(n.hair, hair_t),
                      "learned_person": scores(n.person, person_t)}
    mean = lambda k: float(np.mean([r[k]["iou"] for r in rows.values()]))  # noqa: E731
    res = {"scene": str(args.scene), "model": str(args.model), "config": dataclasses.asdict(cfg),
           "mediapipe": be.mediapipe_version, "views": rows, "fallback_views": be.fallback_views,
           "mean_iou": {k: mean(k) for k in ("portrait_hair", "portrait_person", "learned_hair", "learned_person")},
           "machine": machine_info(torch=torch.__version__, opencv=cv2.__version__)}
    stem = f"portrait_{args.scene.resolve().parent.name if args.scene.name == 'scene' else args.scene.name}"
    write_json(args.out / f"{stem}.json", res)
    lines = [f"# Portrait and learned masks on the rendered views of `{args.scene}`", "",
             f"Command: `.venv/bin/python benchmarks/bench_masks_real.py {' '.join(argv or sys.argv[1:])}`; model "
             f"`{args.model}`; MediaPipe {res['mediapipe']}; views without a face (person-only fallback): "
             f"{res['fallback_views'] or 'none'}.", "",
             "| view | face | portrait hair IoU | portrait person IoU | learned hair IoU | learned person IoU |",
             "|---|---|---|---|---|---|"]
    for k, r in rows.items():
        lines.append(f"| {k} | {'yes' if r['face'] else 'no'} | {r['portrait_hair']['iou']:.3f} | "
                     f"{r['portrait_person']['iou']:.3f} | {r['learned_hair']['iou']:.3f} | {r['learned_person']['iou']:.3f} |")
    mi = res["mean_iou"]
    lines.append(f"| mean | | {mi['portrait_hair']:.3f} | {mi['portrait_person']:.3f} | {mi['learned_hair']:.3f} | "
                 f"{mi['learned_person']:.3f} |")
    (args.out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print(json.dumps(res["mean_iou"]))
    return res


def _row(name: str, s: dict) -> str:
    return f"| {name} | {s['iou']:.3f} | {s['precision']:.3f} | {s['recall']:.3f} | {s['pixels']} |"


def _markdown(r: dict, argv) -> str:
    p, t = r["portrait"], r["targets"]
    met = lambda v, k: "met" if v >= t[k] else "NOT met"  # noqa: E731
    lines = ["# Portrait masks on a real photo: `skimage.data.astronaut()` against hand-drawn labels", "",
             "![photo | portrait masks with label outlines | network hair probability](astronaut_portrait.png)", "",
             "Left: the photo. Middle: the `portrait` backend's masks (hair red, bust green) with the hand-drawn "
             "label outlines (hair yellow, person cyan; `benchmarks/labels/`, drawn by eye as their README says). "
             "Right: the learned network's hair probability (its input).", "",
             f"Command: `.venv/bin/python benchmarks/bench_masks_real.py {' '.join(argv or sys.argv[1:])}`; "
             f"model `{r['model']}`, MediaPipe {r['mediapipe']}, person source `{r['config']['person_source']}`; "
             f"worker {r['worker_wall_s']:.1f} s wall (one subprocess: import + 3 models), refinement "
             f"{r['view_wall_s']:.2f} s per view; machine: {r['machine'].get('cpus')} CPUs, load "
             f"{r['machine'].get('load_avg_1min', float('nan')):.1f}.", "",
             "| mask | IoU | precision | recall | pixels |", "|---|---|---|---|---|",
             _row("portrait hair", p["hair"]), _row("portrait person", p["person"]),
             _row("learned alone: hair", r["learned_alone"]["hair"]),
             _row("learned alone: person", r["learned_alone"]["person"]), "",
             f"Targets: hair IoU >= {t['hair_iou']} -> {met(p['hair']['iou'], 'hair_iou')} ({p['hair']['iou']:.3f}); "
             f"person IoU >= {t['person_iou']} -> {met(p['person']['iou'], 'person_iou')} ({p['person']['iou']:.3f}). "
             "The hair label is uncertain by about +-0.05 IoU (labels README).", "",
             "## Where the errors come from", "", "Person sources (MediaPipe segmentation > 0.5 alone):", "",
             "| source | IoU | precision | recall | pixels |", "|---|---|---|---|---|"]
    lines += [_row(k, v) for k, v in r["person_sources"].items()]
    if "ceiling" in r:
        c = r["ceiling"]
        lines += ["", "Share of the hair label that the restriction keeps reachable: "
                  f"inside the head region {100 * c['hair_label_in_region']:.1f} %, inside the person mask "
                  f"{100 * c['hair_label_in_person']:.1f} %, inside both and off the face core "
                  f"{100 * c['hair_label_in_allowed']:.1f} % (the recall ceiling); on the face core "
                  f"{100 * c['hair_label_on_face_core']:.1f} %. Calling every allowed pixel hair scores IoU "
                  f"{c['allowed_iou_if_all_hair']:.3f}.", "", "Variants of the hair step:", "",
                  "| variant | IoU | precision | recall | pixels |", "|---|---|---|---|---|"]
        for k, v in r["variants"].items():
            lines.append(_row(k, v["hair"] if "hair" in v else v))
        lines += ["", f"Refinement record: `{json.dumps(r['record'])}`."]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
