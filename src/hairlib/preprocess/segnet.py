"""The ``learned`` mask backend: a small U-Net trained on our own synthetic renders.

Three classes per pixel: 0 background, 1 bust (person, not hair), 2 hair. Input: an RGB
image letterboxed (aspect kept, padded with the border colour) to ``input_size`` square,
scaled to [0, 1] and normalised by ``(x - 0.5) / 0.25``. Architecture: 4 levels of two
3x3 conv + BatchNorm + ReLU (``channels`` e.g. 16-32-48-64), max-pool down, bilinear up
with skip concatenation, a 1x1 conv head (CPU-friendly: 0.23 M parameters at 16-32-48-64).

Training (:func:`train_segnet`): data from :mod:`hairlib.preprocess.seg_data` cached in
``<out>/data``, each example made by :func:`~hairlib.preprocess.seg_data.synthesize_view`
(portrait framing, backgrounds, clothes, re-tints, camera jitter); the last
``held_out_subjects`` subjects are never trained on and give the IoU report
``<out>/reports/segnet_eval.{csv,md}`` on two sets: ``plain`` (the render composited on a
random background, nothing else: the protocol of the 0.9 hair-IoU target) and ``portrait``
(the full training synthesis with a fixed seed). The real-photo check
(:func:`astronaut_check`) runs the backend on ``skimage.data.astronaut()``, which no
training example is drawn from, and writes ``astronaut_overlay.png`` and ``astronaut.md``.
Adam with one-cycle decay; loss =
cross-entropy + soft Dice of the hair class; checkpoints, resume, divergence guard and loss
curves from :mod:`hairlib.prior.training` (``<out>/checkpoints``, ``<out>/curve.{csv,png}``).
The final model is ``<out>/segnet.pt`` (state dict + architecture + profile).
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from hairlib.preprocess.segnet_config import SEGNET_PROFILES, SegNetConfig
from hairlib.preprocess.mask_common import overlay, postprocess_masks
from hairlib.preprocess.seg_data import (LABEL_BUST, LABEL_HAIR, SegDataConfig, composite_background,
                                         generate_seg_dataset, labels_from_coverage, load_seg_arrays,
                                         random_background, synthesize_view)

log = logging.getLogger("hairlib.masks")

MEAN, STD = 0.5, 0.25
# Profiles: hairlib.preprocess.segnet_config.SEGNET_PROFILES (SegNetConfig).


def _block(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
                         nn.Conv2d(cout, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class SegNet(nn.Module):
    """U-Net: (B, 3, H, W) normalised RGB -> (B, 3, H, W) logits; H, W divisible by 2^(levels-1)."""

    def __init__(self, channels: tuple[int, ...] = (16, 32, 48, 64), num_classes: int = 3) -> None:
        super().__init__()
        ch = tuple(int(c) for c in channels)
        if len(ch) < 2 or min(ch) < 1:
            raise ValueError(f"preprocess/segnet.py SegNet: channels must be >= 2 positive ints, got {channels!r}")
        self.channels = ch
        self.enc = nn.ModuleList([_block(3 if i == 0 else ch[i - 1], c) for i, c in enumerate(ch)])
        self.dec = nn.ModuleList([_block(ch[i + 1] + ch[i], ch[i]) for i in range(len(ch) - 1)])
        self.head = nn.Conv2d(ch[0], num_classes, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        skips = []
        for i, enc in enumerate(self.enc):
            x = enc(x if i == 0 else F.max_pool2d(x, 2))
            skips.append(x)
        x = skips.pop()
        for i in range(len(self.dec) - 1, -1, -1):
            s = skips.pop()
            x = F.interpolate(x, size=s.shape[-2:], mode="bilinear", align_corners=False)
            x = self.dec[i](torch.cat([x, s], 1))
        return self.head(x)


def to_tensor(images: np.ndarray) -> torch.Tensor:
    """(B, S, S, 3) or (S, S, 3) uint8 RGB -> (B, 3, S, S) float32 normalised input."""
    a = np.asarray(images)
    if a.ndim == 3:
        a = a[None]
    return (torch.from_numpy(np.ascontiguousarray(a)).permute(0, 3, 1, 2).float() / 255.0 - MEAN) / STD


def letterbox(image: np.ndarray, size: int) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """Resize (aspect kept) into a size x size square, border-replicate padded.

    Returns:
        the (size, size, 3) image and (x0, y0, w, h) of the image's box inside it.
    """
    h, w = image.shape[:2]
    s = size / max(h, w)
    nw, nh = max(1, round(w * s)), max(1, round(h * s))
    interp = cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR
    r = cv2.resize(image, (nw, nh), interpolation=interp)
    x0, y0 = (size - nw) // 2, (size - nh) // 2
    out = cv2.copyMakeBorder(r, y0, size - nh - y0, x0, size - nw - x0, cv2.BORDER_REPLICATE)
    return out, (x0, y0, nw, nh)


@torch.no_grad()
def predict_probs(model: SegNet, image: np.ndarray, input_size: int, device: torch.device | str = "cpu") -> np.ndarray:
    """Class probabilities of an (H, W, 3) uint8 RGB image of any size: (3, H, W) float32."""
    h, w = image.shape[:2]
    sq, (x0, y0, bw, bh) = letterbox(image, input_size)
    model.eval()
    logits = model(to_tensor(sq).to(device))
    p = torch.softmax(logits, 1)[0].cpu().numpy()[:, y0:y0 + bh, x0:x0 + bw]
    return np.stack([cv2.resize(c, (w, h), interpolation=cv2.INTER_LINEAR) for c in p]).astype(np.float32)


def load_segnet(path: str | Path, device: torch.device | str = "cpu") -> tuple[SegNet, int]:
    """Load ``segnet.pt`` written by :func:`train_segnet`; returns (model in eval mode, input_size)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: segnet model file not found (train it with train_segnet / the 'learned' rule)")
    try:
        state = torch.load(path, map_location=device, weights_only=False)
        model = SegNet(tuple(state["channels"]))
        model.load_state_dict(state["model"])
    except Exception as e:  # noqa: BLE001
        raise ValueError(f"{path}: not a segnet model file ({type(e).__name__}: {e})") from e
    return model.to(device).eval(), int(state["input_size"])


def iou(pred: np.ndarray, target: np.ndarray) -> float:
    """Intersection over union of two boolean masks (1.0 when both are empty)."""
    u = np.logical_or(pred, target).sum()
    return float(np.logical_and(pred, target).sum() / u) if u else 1.0


def _loss(logits: torch.Tensor, labels: torch.Tensor) -> tuple[torch.Tensor, dict[str, float]]:
    ce = F.cross_entropy(logits, labels)
    p = torch.softmax(logits, 1)[:, LABEL_HAIR]
    t = (labels == LABEL_HAIR).float()
    dice = 1.0 - (2 * (p * t).sum() + 1.0) / (p.sum() + t.sum() + 1.0)
    total = ce + dice
    return total, {"total": float(total.detach()), "ce": float(ce.detach()), "dice_hair": float(dice.detach())}


def held_out_set(rgb, hair, bust, seed: int, kind: str = "plain", out_size: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Held-out views with fixed-seed randomness: ``plain`` = composited on a random background
    at render size, nothing else; ``portrait`` = :func:`synthesize_view` at ``out_size``."""
    if kind == "plain":
        rng = np.random.default_rng([seed, 7])
        imgs = np.stack([composite_background(rgb[i], hair[i], bust[i], random_background(rng, rgb.shape[1]))
                         for i in range(len(rgb))])
        return imgs, labels_from_coverage(hair, bust)
    if kind == "portrait":
        rng = np.random.default_rng([seed, 8])
        pairs = [synthesize_view(rgb[i], hair[i], bust[i], rng, int(out_size or rgb.shape[1])) for i in range(len(rgb))]
        return np.stack([p[0] for p in pairs]), np.stack([p[1] for p in pairs])
    raise ValueError(f"preprocess/segnet.py held_out_set: kind must be 'plain' or 'portrait', got {kind!r}")


def evaluate(model: SegNet, images: np.ndarray, labels: np.ndarray, input_size: int, device="cpu",
             set_name: str = "plain") -> list[dict]:
    """Per-view IoU of hair, bust and person (hair + bust) plus the trivial all-hair baseline."""
    rows = []
    for i, (img, lab) in enumerate(zip(images, labels)):
        cls = predict_probs(model, img, input_size, device).argmax(0)
        th = lab == LABEL_HAIR
        rows.append({"set": set_name, "view": i, "iou_hair": iou(cls == LABEL_HAIR, th), "iou_bust": iou(cls == LABEL_BUST, lab == LABEL_BUST),
                     "iou_person": iou(cls > 0, lab > 0), "baseline_all_hair_iou": iou(np.ones_like(th), th),
                     "hair_fraction": float(th.mean())})
    return rows


_METRICS = ("iou_hair", "iou_bust", "iou_person", "baseline_all_hair_iou")


def _write_eval(rep: Path, rows: list[dict], info: dict) -> dict:
    """Write ``segnet_eval.{csv,md}``; returns the means of the ``plain`` set (the target's protocol)
    plus ``portrait_<metric>`` means."""
    import pandas as pd

    rep.mkdir(parents=True, exist_ok=True)
    df = pd.DataFrame(rows)
    df.to_csv(rep / "segnet_eval.csv", index=False)
    lines = ["# Segnet evaluation on held-out synthetic renders", "",
             f"profile `{info['profile']}`, {info['held_out_subjects']} held-out subjects never trained on; "
             f"{info['steps']} steps, train wall {info['train_wall_s']:.0f} s, CPU {info['train_cpu_s']:.0f} s "
             f"({info['device']}, {torch.get_num_threads()} threads, 1-min load average at the end "
             f"{info.get('load_avg_1min', float('nan')):.1f}).", "",
             "* `plain`: each held-out view composited on a random background, no other change "
             "(the protocol of the hair-IoU >= 0.9 target);",
             "* `portrait`: the same views through the full training synthesis (portrait framing, clothes, "
             "re-tints, camera jitter) with a fixed seed.", "",
             "| set | views | metric | mean | min |", "|---|---|---|---|---|"]
    out: dict = {}
    for name, g in df.groupby("set", sort=False):
        for k in _METRICS:
            lines.append(f"| {name} | {len(g)} | {k} | {float(g[k].mean()):.3f} | {float(g[k].min()):.3f} |")
            out[k if name == "plain" else f"{name}_{k}"] = float(g[k].mean())
    lines += ["", f"Target: hair IoU >= 0.9 on `plain` -> {'met' if out['iou_hair'] >= 0.9 else 'NOT met'} "
              f"({out['iou_hair']:.3f})."]
    (rep / "segnet_eval.md").write_text("\n".join(lines) + "\n")
    return out


# skimage.data.astronaut() (512 x 512): rows read off the photo by eye once, used only when
# OpenCV's Haar cascades (shipped in the opencv wheel) find no face / eyes. The detector gives
# face box (177, 66, 95, 95) and eye centres at rows 101 and 103.5 on this photo.
ASTRONAUT_EYE_ROW = 102  # pixel row through both pupils
ASTRONAUT_FACE_BOX = (177, 66, 95, 95)  # x, y, w, h: brows to chin


def _face_and_eyes(img: np.ndarray) -> tuple[tuple[int, int, int, int], int, str]:
    """Face box (x, y, w, h) and eye row of the largest frontal face (OpenCV Haar cascades)."""
    import os

    grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    root = getattr(getattr(cv2, "data", None), "haarcascades", "")
    face = cv2.CascadeClassifier(os.path.join(root, "haarcascade_frontalface_default.xml"))
    eyes = cv2.CascadeClassifier(os.path.join(root, "haarcascade_eye.xml"))
    if face.empty() or eyes.empty():
        return ASTRONAUT_FACE_BOX, ASTRONAUT_EYE_ROW, "constants (no Haar cascade files)"
    f = face.detectMultiScale(grey, 1.1, 5)
    if len(f) == 0:
        return ASTRONAUT_FACE_BOX, ASTRONAUT_EYE_ROW, "constants (no face detected)"
    x, y, w, h = (int(v) for v in max(f, key=lambda r: r[2] * r[3]))
    e = eyes.detectMultiScale(grey[y:y + h, x:x + w], 1.1, 5)
    e = [r for r in e if r[1] + r[3] / 2 < 0.6 * h]  # eyes sit in the upper part of the face box
    if len(e) == 0:
        return (x, y, w, h), ASTRONAUT_EYE_ROW, "Haar face box, eye row constant (no eyes detected)"
    return (x, y, w, h), int(round(y + float(np.mean([r[1] + r[3] / 2 for r in e])))), "Haar face and eye cascades"


def astronaut_check(model: SegNet, input_size: int, out_png: Path, device="cpu") -> dict:
    """The learned backend (network + :func:`postprocess_masks`) on ``skimage.data.astronaut()``.

    Writes ``out_png`` = [photo | overlay: hair red, bust green, head box and eye row yellow |
    hair probability] and ``astronaut.md`` beside it. No hair labels are used: the numbers
    come from the predicted masks and a face detector (OpenCV Haar cascades): the head box is
    the face box widened by half its width on each side and raised by 0.7 of its height (it
    holds this short hair style: by eye her hair spans rows ~15-140, columns ~150-300).
    Reported: hair and bust area; share of the predicted hair inside the head box (the rest
    is certainly wrong for this photo) and above the eye row inside it (top of the head);
    ``head_top_hair_cover``: the fraction of the head box above the eye row and outside the
    face box predicted hair (by eye about half of that region is her hair, the rest backdrop,
    so about 0.5 is what a correct mask gives); share of the image below the face box
    predicted person (the spacesuit and helmet fill most of it).
    """
    import skimage.data

    from hairlib.io.images import write_image

    img = skimage.data.astronaut()
    H, W = img.shape[:2]
    p = predict_probs(model, img, input_size, device)
    m = postprocess_masks(p[LABEL_HAIR], p[LABEL_BUST] + p[LABEL_HAIR])
    hair, bust = m.hair, m.bust
    (fx, fy, fw, fh), eye, how = _face_and_eyes(img)
    hx0, hx1 = max(0, int(fx - 0.5 * fw)), min(W, int(fx + 1.5 * fw))
    hy0, hy1 = max(0, int(fy - 0.7 * fh)), min(H, fy + fh)
    head = np.zeros((H, W), bool)
    head[hy0:hy1, hx0:hx1] = True
    top = head.copy()
    top[eye:] = False
    top[fy:fy + fh, fx:fx + fw] = False
    ov = overlay(img, hair.astype(np.float32), bust.astype(np.float32))
    cv2.rectangle(ov, (hx0, hy0), (hx1 - 1, hy1 - 1), (255, 255, 0), 1)
    ov[eye, hx0:hx1:4] = (255, 255, 0)
    prob = np.repeat(np.round(p[LABEL_HAIR] * 255).astype(np.uint8)[..., None], 3, 2)
    write_image(out_png, np.concatenate([img, ov, prob], 1))
    n_hair = int(hair.sum())
    share = lambda region: float((hair & region).sum() / n_hair) if n_hair else 0.0  # noqa: E731
    res = {"image": "skimage.data.astronaut()", "size": [H, W], "input_size": int(input_size), "detector": how,
           "face_box_xywh": [fx, fy, fw, fh], "eye_row": eye, "head_box_xyxy": [hx0, hy0, hx1, hy1],
           "hair_px": n_hair, "hair_fraction": float(hair.mean()), "bust_fraction": float(bust.mean()),
           "hair_share_in_head_box": share(head), "hair_share_above_eyes_in_head_box": share(top),
           "head_top_hair_cover": float((hair & top).sum() / max(int(top.sum()), 1)),
           "person_fraction_below_face": float((hair | bust)[hy1:].mean()) if hy1 < H else 0.0,
           "face_box_predicted_hair": float(hair[fy:fy + fh, fx:fx + fw].mean())}
    (Path(out_png).parent / "astronaut.md").write_text(_astronaut_md(res, Path(out_png).name))
    return res


def _describe(r: dict) -> str:
    """Plain-words reading of the astronaut numbers (thresholds stated in the sentences)."""
    out = []
    if r["hair_px"] < 1200:
        out.append("The network finds almost no hair (under 1,200 px; her hair is roughly 10-15k px).")
    cover = r["head_top_hair_cover"]
    out.append(f"It labels {100 * cover:.0f} % of the top-of-head region hair, where about 50 % is right by eye "
               + ("(most of the hair above the eyes is found)." if cover >= 0.35 else "(much of that hair is missed)."))
    wrong = 1.0 - r["hair_share_in_head_box"]
    out.append(f"{100 * wrong:.0f} % of the predicted hair lies outside the head box, i.e. is false "
               + ("(few false positives)." if wrong < 0.2 else "(many false positives elsewhere in the photo)."))
    out.append(f"Hair predicted on the face: {100 * r['face_box_predicted_hair']:.0f} % of the face box. "
               f"Person (hair or bust) below the face: {100 * r['person_fraction_below_face']:.0f} % of that part "
               "of the image (the suit, collar ring and helmet fill roughly 70-85 % of it).")
    return " ".join(out)


def _astronaut_md(r: dict, png: str) -> str:
    return "\n".join([
        "# Learned masks on a real photo: `skimage.data.astronaut()`", "",
        f"![photo, masks, hair probability]({png})", "",
        "Left: the photo. Middle: the learned backend's masks after post-processing (hair red, bust green); "
        "yellow: the head box and the eye row from the face detector. Right: the network's hair probability.", "",
        "The photo is never trained on (training: our synthetic renders composited on `skimage.data` "
        "images other than this one). It has no labels here, so the numbers use none: the head box is "
        f"the detected face box ({r['detector']}) widened by half its width each side and raised by 0.7 of "
        "its height; by eye her short hair lies inside it.", "",
        "| quantity | value |", "|---|---|",
        f"| predicted hair area | {r['hair_px']} px = {100 * r['hair_fraction']:.1f} % of the image "
        "(her hair, by eye: roughly 10-15k px, 4-6 %) |",
        f"| predicted bust area | {100 * r['bust_fraction']:.1f} % of the image |",
        f"| share of predicted hair inside the head box | {100 * r['hair_share_in_head_box']:.1f} % |",
        f"| share of predicted hair above the eye row (row {r['eye_row']}) inside the head box | "
        f"{100 * r['hair_share_above_eyes_in_head_box']:.1f} % |",
        f"| top-of-head region (head box above the eyes, outside the face box) predicted hair | "
        f"{100 * r['head_top_hair_cover']:.1f} % (by eye about half of this region is her hair, the rest backdrop: "
        "~50 % is what a correct mask gives) |",
        f"| face box predicted hair | {100 * r['face_box_predicted_hair']:.1f} % |",
        f"| image below the face box predicted person | {100 * r['person_fraction_below_face']:.1f} % |", "",
        "**Reading (generated from the numbers):** " + _describe(r), ""])


def train_segnet(out_dir: str | Path, *, config: SegNetConfig | None = None, profile: str = "preview",
                 device="auto", seed: int | None = None, steps: int | None = None, threads: int = 1) -> Path:
    """Render (or reuse) the synthetic data, train (resuming from the newest checkpoint), evaluate.

    Args:
        out_dir: run folder (data cache, checkpoints, curve, reports, segnet.pt, config.json).
        config: the resolved config (rule ``segnet``); None: the ``profile``'s
            (:data:`hairlib.preprocess.segnet_config.SEGNET_PROFILES`).
        device: config device string or a ``torch.device`` (``hairlib.device.resolve_device``).
        seed: replaces the config's ``seed`` (data, sampling and initialisation) when given.
        steps: replaces the config's step count when given.
        threads: torch CPU threads (the rule's ``threads``): on the shared 2-core machine a training
            step at 64 px took 0.06 s CPU with 1 thread and 1.0 s with 2 (OpenMP spin under load).
    Returns:
        path of ``<out_dir>/segnet.pt``.
    """
    from dataclasses import replace

    from hairlib.device import configure_torch
    from hairlib.prior.training import CheckpointManager, CurveLogger, LossGuard
    from hairlib.stage_config import override, write_config

    if config is None:
        if profile not in SEGNET_PROFILES:
            raise ValueError(f"config key 'profile': unknown profile {profile!r}; choose one of {sorted(SEGNET_PROFILES)}")
        config = SEGNET_PROFILES[profile]
    cfg_obj = override(config, {"seed": seed, "steps": steps}, "segnet")
    seed = int(cfg_obj.seed)
    n_steps = int(cfg_obj.steps)
    dev = configure_torch(device, threads)
    out = Path(out_dir)
    write_config(cfg_obj, out / "config.json")
    t0, c0 = time.perf_counter(), time.process_time()
    dcfg = replace(cfg_obj.data, seed=seed)
    paths = generate_seg_dataset(out / "data", dcfg)
    n_hold = int(cfg_obj.held_out_subjects)
    if not 0 < n_hold < len(paths):
        raise ValueError(f"preprocess/segnet.py: config needs 0 < held_out_subjects < num_subjects, got {n_hold}")
    rgb, hair, bust = load_seg_arrays(paths[:-n_hold])
    data_s = time.perf_counter() - t0

    torch.manual_seed(seed)
    model = SegNet(cfg_obj.channels).to(dev)
    opt = torch.optim.Adam(model.parameters(), lr=cfg_obj.lr)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg_obj.lr, total_steps=n_steps, pct_start=0.1)
    rng = np.random.default_rng([seed, 1])
    ckpt = CheckpointManager(out / "checkpoints", every_steps=int(cfg_obj.ckpt_every), keep=2)
    guard = LossGuard(checkpoints=ckpt)
    cfg = {"profile": profile if config is SEGNET_PROFILES.get(profile) else "custom", "steps": n_steps, "seed": seed,
           "channels": list(cfg_obj.channels)}
    st = ckpt.resume(model=model, optimizer=opt, scheduler=sched, generators={"sample": rng}, map_location=dev)
    start = 0 if st is None else int(st["step"])
    if st is not None:
        guard.load_state_dict(st["extra"].get("guard", {}))
        log.info("segnet: resumed from %s at step %d", st["path"], start)
    curve = CurveLogger(out / "curve.csv", out / "curve.png", resume_step=start if st else None)
    size, bs = int(cfg_obj.input_size), int(cfg_obj.batch)
    t1, c1 = time.perf_counter(), time.process_time()
    model.train()
    for step in range(start + 1, n_steps + 1):
        idx = rng.integers(len(rgb), size=bs)
        xs, ys = [], []
        for i in idx:
            x, y = synthesize_view(rgb[i], hair[i], bust[i], rng, size)
            xs.append(x)
            ys.append(y)
        x = to_tensor(np.stack(xs)).to(dev)
        y = torch.from_numpy(np.stack(ys).astype(np.int64)).to(dev)
        loss, terms = _loss(model(x), y)
        guard.check(step, terms)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        if step % 10 == 0 or step == n_steps:
            curve.log(step, terms, sched.get_last_lr()[0])
        if step % 100 == 0:
            log.info("segnet: step %d/%d loss %.4f (%.0f s)", step, n_steps, terms["total"], time.perf_counter() - t1)
        if ckpt.due(step) or step == n_steps:
            ckpt.save(step, model=model, optimizer=opt, scheduler=sched, config=cfg, generators={"sample": rng},
                      extra={"guard": guard.state_dict()})
    train_wall, train_cpu = time.perf_counter() - t1, time.process_time() - c1
    curve.plot()
    model.eval()
    final = out / "segnet.pt"
    from hairlib.prior.training import atomic_torch_save

    atomic_torch_save({"model": model.state_dict(), "channels": list(cfg_obj.channels), "input_size": size,
                       "profile": profile, "seed": seed, "steps": n_steps}, final)
    hr, hh, hb = load_seg_arrays(paths[-n_hold:])
    import os

    info = {"profile": profile, "held_out_subjects": n_hold, "steps": n_steps, "train_wall_s": train_wall,
            "train_cpu_s": train_cpu, "device": str(dev), "load_avg_1min": os.getloadavg()[0]}
    rows = []
    for kind in ("plain", "portrait"):
        imgs, labs = held_out_set(hr, hh, hb, seed, kind, size)
        rows += evaluate(model, imgs, labs, size, dev, kind)
    mean = _write_eval(out / "reports", rows, info)
    astro = astronaut_check(model, size, out / "reports" / "astronaut_overlay.png", dev)
    summary = {**info, **mean, "astronaut": astro, "data_s": data_s, "resumed_from_step": start,
               "total_wall_s": time.perf_counter() - t0, "total_cpu_s": time.process_time() - c0,
               "note": "train_wall_s / train_cpu_s cover this invocation's steps only (after any resume)"}
    (out / "reports" / "segnet_train.json").write_text(json.dumps(summary, indent=2))
    log.info("segnet: hair IoU %.3f (baseline %.3f), bust %.3f, person %.3f", mean["iou_hair"],
             mean["baseline_all_hair_iou"], mean["iou_bust"], mean["iou_person"])
    return final
