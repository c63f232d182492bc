"""Hair, bust and person masks per view: backends, post-processing and the folder-level entry.

Backends (``compute_masks_dir(..., backend=...)``), chosen per subject:

* ``provided``: the scene's own ``masks/hair`` plus ``masks/bust`` or ``masks/person``
  (synthetic subjects; user-supplied masks). An H3DS import holds only ``masks/person``:
  hair then needs another backend or user hair masks, and this backend says so.
* ``onnx``: the user's segmentation model run by onnxruntime (:class:`OnnxMaskConfig`).
* ``learned``: our small U-Net trained on synthetic renders (``hairlib.preprocess.segnet``).
* ``portrait``: real photos: MediaPipe person segmentation and face mesh plus the U-Net's hair,
  refined by a colour model (``hairlib.preprocess.masks_portrait``).

Every backend yields per-pixel hair and person probabilities; :func:`postprocess_masks`
thresholds them, fills holes and drops islands smaller than a fraction of the image area,
and sets bust = person minus hair. Masks are written as 8-bit PNGs (0 / 255).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np

from hairlib.io.images import read_image, read_mask, write_image, write_mask
from hairlib.preprocess.mask_common import (  # noqa: F401 - re-exported: what every backend shares
    PostprocessConfig, ViewMasks, drop_small_islands, fill_small_holes, list_view_images, overlay, postprocess_masks,
)
from hairlib.preprocess.mask_learned import LearnedBackend  # noqa: F401 - re-exported

log = logging.getLogger("hairlib.masks")

BACKENDS = ("provided", "onnx", "learned", "portrait")


@dataclass
class OnnxMaskConfig:
    """The user's ONNX segmentation model.

    Attributes:
        model_path: the .onnx file.
        input_size: (width, height) the model takes; images are resized to it (aspect not kept).
        mean, std: per-channel normalisation of x in [0, 1]: (x - mean) / std, in ``channel_order``.
        channel_order: "RGB" or "BGR".
        layout: "NCHW" or "NHWC", of both the input and output 0.
        hair_class_ids: output classes that are hair.
        person_class_ids: classes that are the person but not hair (face, skin, clothes, ...).
        output: "logits" (softmax over classes applied) or "probs"; the model's output 0,
            (1, C, h, w) for NCHW, (1, h, w, C) for NHWC.
    """

    model_path: str | Path
    input_size: tuple[int, int] = (512, 512)
    mean: tuple[float, float, float] = (0.485, 0.456, 0.406)
    std: tuple[float, float, float] = (0.229, 0.224, 0.225)
    channel_order: Literal["RGB", "BGR"] = "RGB"
    layout: Literal["NCHW", "NHWC"] = "NCHW"
    hair_class_ids: tuple[int, ...] = (1,)
    person_class_ids: tuple[int, ...] = (2,)
    output: Literal["logits", "probs"] = "logits"

    def validate(self) -> None:
        """Raise ValueError naming the key when a field is out of range."""
        where = "preprocess/masks.py OnnxMaskConfig"
        if not Path(self.model_path).is_file():
            raise ValueError(f"{self.model_path}: ONNX model file not found ({where} key 'model_path')")
        w, h = self.input_size
        if int(w) < 1 or int(h) < 1:
            raise ValueError(f"{where}: key 'input_size' must be positive (width, height), got {self.input_size!r}")
        if len(self.mean) != 3 or len(self.std) != 3 or min(self.std) <= 0:
            raise ValueError(f"{where}: keys 'mean'/'std' need 3 values each, std > 0")
        for key, allowed in (("channel_order", ("RGB", "BGR")), ("layout", ("NCHW", "NHWC")), ("output", ("logits", "probs"))):
            if getattr(self, key) not in allowed:
                raise ValueError(f"{where}: key '{key}' must be one of {allowed}, got {getattr(self, key)!r}")
        if not self.hair_class_ids or set(self.hair_class_ids) & set(self.person_class_ids):
            raise ValueError(f"{where}: key 'hair_class_ids' must be non-empty and disjoint from 'person_class_ids'")


class ProvidedBackend:
    """Masks already in the scene folder: masks/hair plus masks/bust or masks/person."""

    name = "provided"

    def __init__(self, scene_dir: str | Path) -> None:
        root = Path(scene_dir)
        self.hair_dir, self.bust_dir, self.person_dir = root / "masks/hair", root / "masks/bust", root / "masks/person"
        if not self.hair_dir.is_dir():
            has_person = self.person_dir.is_dir()
            raise ValueError(
                f"{self.hair_dir}: the 'provided' mask backend needs hair masks but the scene has none"
                + (" (only masks/person, as an H3DS import gives: use the 'onnx' or 'learned' backend, or put your own "
                   "hair masks in masks/hair)" if has_person else " (use the 'onnx' or 'learned' backend)"))
        if not (self.bust_dir.is_dir() or self.person_dir.is_dir()):
            raise ValueError(f"{root / 'masks'}: the 'provided' backend needs masks/bust or masks/person next to masks/hair")

    def predict(self, image: np.ndarray, view: str) -> tuple[np.ndarray, np.ndarray]:
        """(hair, person) maps of view ``view`` read from the scene (person = hair + bust, or the person mask)."""
        hair = read_mask(self.hair_dir / f"{view}.png")
        if self.person_dir.is_dir():
            other = read_mask(self.person_dir / f"{view}.png")
        else:
            other = read_mask(self.bust_dir / f"{view}.png")
        for m, what in ((hair, self.hair_dir), (other, self.person_dir if self.person_dir.is_dir() else self.bust_dir)):
            if m.shape != image.shape[:2]:
                raise ValueError(f"{what / (view + '.png')}: mask is {m.shape[1]}x{m.shape[0]} but image of view {view} "
                                 f"is {image.shape[1]}x{image.shape[0]}")
        return hair, np.maximum(hair, other)


class OnnxBackend:
    """The user's ONNX model (onnxruntime, CPU provider unless ``providers`` says otherwise)."""

    name = "onnx"

    def __init__(self, cfg: OnnxMaskConfig, providers: list[str] | None = None) -> None:
        import onnxruntime as ort

        cfg.validate()
        self.cfg = cfg
        try:
            self.sess = ort.InferenceSession(str(cfg.model_path), providers=providers or ["CPUExecutionProvider"])
        except Exception as e:  # noqa: BLE001
            raise ValueError(f"{cfg.model_path}: onnxruntime cannot load this model ({type(e).__name__}: {e})") from e
        self.input_name = self.sess.get_inputs()[0].name

    def predict(self, image: np.ndarray, view: str) -> tuple[np.ndarray, np.ndarray]:
        """(hair, person) probabilities at the image's size: resize, normalise, run, softmax, resize back."""
        c = self.cfg
        h, w = image.shape[:2]
        x = cv2.resize(image, (int(c.input_size[0]), int(c.input_size[1])), interpolation=cv2.INTER_AREA
                       if w > c.input_size[0] else cv2.INTER_LINEAR).astype(np.float32) / 255.0
        if c.channel_order == "BGR":
            x = x[:, :, ::-1]
        x = (x - np.asarray(c.mean, np.float32)) / np.asarray(c.std, np.float32)
        x = x.transpose(2, 0, 1)[None] if c.layout == "NCHW" else x[None]
        out = np.asarray(self.sess.run(None, {self.input_name: np.ascontiguousarray(x, np.float32)})[0], np.float64)
        if out.ndim != 4 or out.shape[0] != 1:
            raise ValueError(f"{c.model_path}: model output must be (1, C, h, w), got {out.shape} (view {view})")
        if c.layout == "NHWC":  # (1, h, w, C) -> (1, C, h, w)
            out = out.transpose(0, 3, 1, 2)
        n_cls = out.shape[1]
        ids = list(c.hair_class_ids) + list(c.person_class_ids)
        if max(ids) >= n_cls or min(ids) < 0:
            raise ValueError(f"{c.model_path}: class ids {ids} outside the model's {n_cls} output classes")
        p = out[0]
        if c.output == "logits":
            p = np.exp(p - p.max(0, keepdims=True))
            p /= p.sum(0, keepdims=True)
        hair = p[list(c.hair_class_ids)].sum(0)
        person = hair + (p[list(c.person_class_ids)].sum(0) if c.person_class_ids else 0.0)
        up = lambda a: cv2.resize(a.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)  # noqa: E731
        return np.clip(up(hair), 0, 1), np.clip(up(person), 0, 1)


def make_backend(backend: str, scene_dir: str | Path, **opts):
    """Backend object by name. Options: onnx -> ``onnx`` (OnnxMaskConfig or its dict);
    learned -> ``model_path``, ``device``; portrait -> ``model_path``, ``device``, ``venv`` (the
    MediaPipe venv), ``portrait`` (PortraitConfig or its dict)."""
    if backend == "provided":
        return ProvidedBackend(scene_dir)
    if backend == "onnx":
        cfg = opts.get("onnx")
        if isinstance(cfg, dict):
            cfg = OnnxMaskConfig(**cfg)
        if not isinstance(cfg, OnnxMaskConfig):
            raise ValueError("preprocess/masks.py: the 'onnx' backend needs option onnx=OnnxMaskConfig(...) (key 'onnx')")
        return OnnxBackend(cfg)
    if backend == "learned":
        if "model_path" not in opts:
            raise ValueError("preprocess/masks.py: the 'learned' backend needs option model_path (a segnet.pt)")
        return LearnedBackend(opts["model_path"], opts.get("device", "cpu"))
    if backend == "portrait":
        from hairlib.preprocess.masks_portrait import PortraitBackend

        if "model_path" not in opts:
            raise ValueError("preprocess/masks.py: the 'portrait' backend needs option model_path (a segnet.pt)")
        return PortraitBackend(scene_dir, opts["model_path"], venv=opts.get("venv"), device=opts.get("device", "cpu"),
                               config=opts.get("portrait"))
    raise ValueError(f"preprocess/masks.py: unknown mask backend {backend!r}; use one of {BACKENDS}")


def compute_masks_dir(scene_dir: str | Path, out_dir: str | Path, backend: str = "learned", *,
                      post: PostprocessConfig | None = None, min_views: int = 2, **opts) -> dict:
    """Masks for every view of a scene folder.

    Writes ``out_dir/{hair,bust,person}/NNN.png`` (8-bit, 0 / 255), ``out_dir/preview/NNN.png``
    (hair red, bust green over the image) and ``out_dir/masks.json`` (backend, kept views,
    dropped views with reasons). A view whose image is corrupt, or whose hair or person mask
    comes out empty, is dropped with a warning naming it (its files are not written); the
    view names of the others are kept, so a dropped view must also be dropped from the scene.

    Raises:
        ValueError naming the views and reasons when fewer than ``min_views`` views remain.
    """
    out = Path(out_dir)
    views = list_view_images(scene_dir)
    be = make_backend(backend, scene_dir, **opts)
    kept, dropped = [], {}
    for k, (name, path) in enumerate(views):
        try:
            image = read_image(path)
            hair_p, person_p = be.predict(image, name)
            m = postprocess_masks(hair_p, person_p, post)
            if not m.hair.any():
                raise ValueError(f"{path}: view {name}: the hair mask is empty ({backend} backend)")
            if not m.person.any():
                raise ValueError(f"{path}: view {name}: the person mask is empty ({backend} backend)")
        except ValueError as e:
            msg = str(e) if name in str(e) else f"view {name}: {e}"
            log.warning("masks: dropping view %s: %s", name, msg)
            dropped[name] = msg
            continue
        for sub, arr in (("hair", m.hair), ("bust", m.bust), ("person", m.person)):
            write_mask(out / sub / f"{name}.png", arr.astype(np.float32))
        write_image(out / "preview" / f"{name}.png", overlay(image, m.hair.astype(np.float32), m.bust.astype(np.float32)))
        kept.append(name)
        log.info("masks: view %s (%d/%d): hair %.1f%%, bust %.1f%% of pixels", name, k + 1, len(views),
                 100 * m.hair.mean(), 100 * m.bust.mean())
    if len(kept) < int(min_views):
        raise ValueError(f"{scene_dir}: only {len(kept)} of {len(views)} views have usable masks (need {min_views}); "
                         + "; ".join(dropped.values()))
    report = {"backend": backend, "views": kept, "dropped": dropped}
    if backend == "portrait":  # per-view record of the refinement; views without a face (person-only fallback)
        report.update(fallback_views=be.fallback_views, portrait_views=be.records, mediapipe=be.mediapipe_version)
    out.mkdir(parents=True, exist_ok=True)
    (out / "masks.json").write_text(json.dumps(report, indent=2))
    return report
