"""The ``learned`` mask backend: a small U-Net trained on our own synthetic renders.

Three classes per pixel: 0 background, 1 bust (person, not hair), 2 hair. Input: an RGB
image letterboxed (aspect kept, padded with the border colour) to ``input_size`` square,
scaled to [0, 1] and normalised by ``(x - 0.5) / 0.25``. Architecture: 4 levels of two
3x3 conv + BatchNorm + ReLU (``channels`` e.g. 16-32-48-64), max-pool down, bilinear up
with skip concatenation, a 1x1 conv head (CPU-friendly: 0.23 M parameters at 16-32-48-64).

Training (:func:`train_segnet`): data from :mod:`hairlib.preprocess.seg_data` cached in
``<out>/data``; the last ``held_out_subjects`` subjects are never trained on and give the
IoU report ``<out>/reports/segnet_eval.{csv,md}``; Adam with cosine decay; loss =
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

from hairlib.preprocess.masks import overlay
from hairlib.preprocess.seg_data import (LABEL_BUST, LABEL_HAIR, SegDataConfig, augment, composite_background,
                                         generate_seg_dataset, labels_from_coverage, load_seg_arrays,
                                         random_background)

log = logging.getLogger("hairlib.masks")

MEAN, STD = 0.5, 0.25
SEGNET_PROFILES: dict[str, dict] = {
    "test": {"data": dict(num_subjects=2, views_per_subject=4, size=64, num_strands=300, num_points=16, spp=4, mask_spp=2),
             "held_out_subjects": 1, "input_size": 64, "channels": (8, 16, 24, 32), "steps": 80, "batch": 6,
             "lr": 4e-3, "ckpt_every": 30},
    "preview": {"data": dict(num_subjects=30, views_per_subject=6, size=128, num_strands=2000, num_points=32, spp=8,
                             mask_spp=4),
                "held_out_subjects": 4, "input_size": 96, "channels": (16, 32, 48, 64), "steps": 1400, "batch": 8,
                "lr": 3e-3, "ckpt_every": 100},
    "paper": {"data": dict(num_subjects=240, views_per_subject=8, size=192, num_strands=3000, num_points=48, spp=16,
                           mask_spp=8),
              "held_out_subjects": 16, "input_size": 192, "channels": (16, 32, 64, 64), "steps": 20000, "batch": 16,
              "lr": 3e-3, "ckpt_every": 1000},
}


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


def held_out_set(rgb, hair, bust, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Held-out views composited on fixed-seed random backgrounds (no other augmentation)."""
    rng = np.random.default_rng([seed, 7])
    imgs = np.stack([composite_background(rgb[i], hair[i], bust[i], random_background(rng, rgb.shape[1]))
                     for i in range(len(rgb))])
    return imgs, labels_from_coverage(hair, bust)


def evaluate(model: SegNet, images: np.ndarray, labels: np.ndarray, input_size: int, device="cpu") -> list[dict]:
    """Per-view IoU of hair, bust and person (hair + bust) plus the trivial all-hair baseline."""
    rows = []
    for i, (img, lab) in enumerate(zip(images, labels)):
        cls = predict_probs(model, img, input_size, device).argmax(0)
        th = lab == LABEL_HAIR
        rows.append({"view": i, "iou_hair": iou(cls == LABEL_HAIR, th), "iou_bust": iou(cls == LABEL_BUST, lab == LABEL_BUST),
                     "iou_person": iou(cls > 0, lab > 0), "baseline_all_hair_iou": iou(np.ones_like(th), th),
                     "hair_fraction": float(th.mean())})
    return rows


def _write_eval(rep: Path, rows: list[dict], info: dict) -> dict:
    import pandas as pd

    rep.mkdir(parents=True, exist_ok=True)
    df = pd.DataFrame(rows)
    df.to_csv(rep / "segnet_eval.csv", index=False)
    mean = {k: float(df[k].mean()) for k in ("iou_hair", "iou_bust", "iou_person", "baseline_all_hair_iou")}
    lines = ["# Segnet evaluation on held-out synthetic renders", "",
             f"profile `{info['profile']}`, {len(df)} held-out views of {info['held_out_subjects']} subjects never "
             f"trained on, random backgrounds; {info['steps']} steps, train wall {info['train_wall_s']:.0f} s, "
             f"CPU {info['train_cpu_s']:.0f} s ({info['device']}, {torch.get_num_threads()} threads).", "",
             "| metric | mean | min |", "|---|---|---|"]
    lines += [f"| {k} | {mean[k]:.3f} | {float(df[k].min()):.3f} |" for k in mean]
    lines += ["", f"Target: hair IoU >= 0.9 -> {'met' if mean['iou_hair'] >= 0.9 else 'NOT met'}."]
    (rep / "segnet_eval.md").write_text("\n".join(lines) + "\n")
    return mean


def astronaut_check(model: SegNet, input_size: int, out_png: Path, device="cpu") -> dict:
    """Run on ``skimage.data.astronaut()``; writes [photo | overlay] side by side; returns class fractions."""
    import skimage.data

    from hairlib.io.images import write_image

    img = skimage.data.astronaut()
    cls = predict_probs(model, img, input_size, device).argmax(0)
    ov = overlay(img, (cls == LABEL_HAIR).astype(np.float32), (cls == LABEL_BUST).astype(np.float32))
    write_image(out_png, np.concatenate([img, ov], 1))
    return {"hair_fraction": float((cls == LABEL_HAIR).mean()), "bust_fraction": float((cls == LABEL_BUST).mean())}


def train_segnet(out_dir: str | Path, *, profile: str = "preview", device: str = "auto", seed: int = 0,
                 steps: int | None = None, threads: int = 1) -> Path:
    """Render (or reuse) the synthetic data, train (resuming from the newest checkpoint), evaluate.

    Args:
        out_dir: run folder (data cache, checkpoints, curve, reports, segnet.pt).
        profile: a key of SEGNET_PROFILES ("test" | "preview" | "paper").
        device: config device string (``hairlib.device.resolve_device``).
        seed: seeds data, sampling and initialisation.
        steps: override of the profile's step count.
        threads: torch CPU threads; 1 by default: on the shared 2-core machine a training step
            at 64 px took 0.06 s CPU with 1 thread and 1.0 s with 2 (OpenMP spin under load).
    Returns:
        path of ``<out_dir>/segnet.pt``.
    """
    from hairlib.device import resolve_device
    from hairlib.prior.training import CheckpointManager, CurveLogger, LossGuard

    if profile not in SEGNET_PROFILES:
        raise ValueError(f"preprocess/segnet.py: profile {profile!r} not in {sorted(SEGNET_PROFILES)}")
    prof = dict(SEGNET_PROFILES[profile])
    n_steps = int(steps if steps is not None else prof["steps"])
    dev = resolve_device(device)
    torch.set_num_threads(int(threads))
    out = Path(out_dir)
    t0, c0 = time.perf_counter(), time.process_time()
    dcfg = SegDataConfig(**prof["data"], seed=seed)
    paths = generate_seg_dataset(out / "data", dcfg)
    n_hold = int(prof["held_out_subjects"])
    if not 0 < n_hold < len(paths):
        raise ValueError(f"preprocess/segnet.py: profile {profile!r} needs 0 < held_out_subjects < num_subjects")
    rgb, hair, bust = load_seg_arrays(paths[:-n_hold])
    labels = labels_from_coverage(hair, bust)
    data_s = time.perf_counter() - t0

    torch.manual_seed(seed)
    model = SegNet(prof["channels"]).to(dev)
    opt = torch.optim.Adam(model.parameters(), lr=prof["lr"])
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=prof["lr"], total_steps=n_steps, pct_start=0.1)
    rng = np.random.default_rng([seed, 1])
    ckpt = CheckpointManager(out / "checkpoints", every_steps=int(prof["ckpt_every"]), keep=2)
    guard = LossGuard(checkpoints=ckpt)
    cfg = {"profile": profile, "steps": n_steps, "seed": seed, "channels": list(prof["channels"])}
    st = ckpt.resume(model=model, optimizer=opt, scheduler=sched, generators={"sample": rng}, map_location=dev)
    start = 0 if st is None else int(st["step"])
    if st is not None:
        guard.load_state_dict(st["extra"].get("guard", {}))
        log.info("segnet: resumed from %s at step %d", st["path"], start)
    curve = CurveLogger(out / "curve.csv", out / "curve.png", resume_step=start if st else None)
    size, bs = int(prof["input_size"]), int(prof["batch"])
    t1, c1 = time.perf_counter(), time.process_time()
    model.train()
    for step in range(start + 1, n_steps + 1):
        idx = rng.integers(len(rgb), size=bs)
        xs, ys = [], []
        for i in idx:
            img = composite_background(rgb[i], hair[i], bust[i], random_background(rng, rgb.shape[1]))
            x, y = augment(img, labels[i], rng, size)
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

    atomic_torch_save({"model": model.state_dict(), "channels": list(prof["channels"]), "input_size": size,
                       "profile": profile, "seed": seed, "steps": n_steps}, final)
    hr, hh, hb = load_seg_arrays(paths[-n_hold:])
    imgs, labs = held_out_set(hr, hh, hb, seed)
    info = {"profile": profile, "held_out_subjects": n_hold, "steps": n_steps, "train_wall_s": train_wall,
            "train_cpu_s": train_cpu, "device": str(dev)}
    mean = _write_eval(out / "reports", evaluate(model, imgs, labs, size, dev), info)
    astro = astronaut_check(model, size, out / "reports" / "astronaut_overlay.png", dev)
    summary = {**info, **mean, "astronaut": astro, "data_s": data_s, "resumed_from_step": start,
               "total_wall_s": time.perf_counter() - t0, "total_cpu_s": time.process_time() - c0,
               "note": "train_wall_s / train_cpu_s cover this invocation's steps only (after any resume)"}
    (out / "reports" / "segnet_train.json").write_text(json.dumps(summary, indent=2))
    log.info("segnet: hair IoU %.3f (baseline %.3f), bust %.3f, person %.3f", mean["iou_hair"],
             mean["baseline_all_hair_iou"], mean["iou_bust"], mean["iou_person"])
    return final
