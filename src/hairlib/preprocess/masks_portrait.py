"""The ``portrait`` mask backend: person, face and hair on real photos without outside weights.

Per view (issue #15):

* **person**: MediaPipe 0.10.21's bundled segmentation run in the MediaPipe venv
  (``mp_worker.py`` in portrait mode, one subprocess for all views): the selfie segmentation,
  the pose model's segmentation, or their pixelwise maximum (``PortraitConfig.person_source``);
* **face**: the face mesh (face oval, eyes, lips): skin that is never hair
  (:func:`hairlib.preprocess.portrait_refine.face_regions`);
* **hair**: the learned network's hair probability (``hairlib.preprocess.segnet``),
  restricted to the person and the head region (face mesh and pose shoulders), minus the face
  skin, refined by a colour model (GrabCut seeded from the crown and the network, then a guided
  filter) in :func:`hairlib.preprocess.portrait_refine.refine_hair`;
* **bust** = person minus hair (``masks.postprocess_masks``).

A view where the face mesh finds no face keeps the person mask and falls back to the network's
hair probability restricted to the person only (no head region, face skin or colour model),
with a warning naming the view; ``fallback_views`` lists them.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import cv2
import numpy as np

from hairlib.preprocess.portrait_refine import RefineConfig, face_geometry, face_regions, head_region, refine_hair

log = logging.getLogger("hairlib.masks")


@dataclass(frozen=True)
class PortraitConfig:
    """Settings of the portrait backend."""

    person_source: Literal["selfie", "pose", "max"] = "pose"
    """Person probability: MediaPipe's selfie segmentation, the pose model's, or their maximum
    (pose: on the astronaut photo the selfie model also takes the held helmet for person,
    benchmarks/reports/masks/astronaut_portrait.md)."""
    min_detection_confidence: float = 0.5
    """Face-mesh detection threshold."""
    refine: RefineConfig = field(default_factory=RefineConfig)
    """Head region and colour model (``portrait_refine.RefineConfig``)."""
    timeout_s: float = 900.0
    """Limit of the MediaPipe worker subprocess (all views together), seconds."""

    def validate(self) -> None:
        """Raise ValueError naming the key when a value is out of range."""
        if self.person_source not in ("selfie", "pose", "max"):
            raise ValueError(f"preprocess/masks_portrait.py PortraitConfig: key 'person_source' must be selfie, pose or "
                             f"max, got {self.person_source!r}")
        if not 0.0 < float(self.min_detection_confidence) < 1.0:
            raise ValueError("preprocess/masks_portrait.py PortraitConfig: key 'min_detection_confidence' must be in (0, 1)")


@dataclass
class PortraitCues:
    """What the MediaPipe worker found in one view (pixels, as ``mp_worker.py`` documents).

    Attributes:
        selfie: (H, W) float32 selfie-segmentation person probability.
        pose_seg: (H, W) float32 pose-model person probability, or None (no pose found).
        points: (478, 3) face-mesh points (u, v, z) or None (no face found).
        pose: (33, 3) BlazePose points (u, v, visibility) or None.
        contours: face-mesh edge lists by name (face_oval, left_eye, ...).
    """

    selfie: np.ndarray
    pose_seg: np.ndarray | None
    points: np.ndarray | None
    pose: np.ndarray | None
    contours: dict[str, list]

    def person_prob(self, source: str) -> np.ndarray:
        """(H, W) float32 person probability from ``source`` (selfie | pose | max)."""
        if source == "selfie" or self.pose_seg is None:
            return self.selfie
        if source == "pose":
            return self.pose_seg
        return np.maximum(self.selfie, self.pose_seg)


def run_portrait_worker(image_paths: list[Path], *, venv: str | Path | None = None,
                        min_detection_confidence: float = 0.5, timeout_s: float = 900.0) -> tuple[list[PortraitCues], str]:
    """Run ``mp_worker.py`` in portrait mode on all images; returns their cues and the MediaPipe version.

    Raises:
        ValueError naming the worker / image when the venv is missing, the worker fails, or an
        image cannot be read.
    """
    from hairlib.preprocess.landmarks import mediapipe_venv_python

    py = mediapipe_venv_python(venv)
    worker = Path(__file__).with_name("mp_worker.py")
    with tempfile.TemporaryDirectory(prefix="hairlib_mp_portrait_") as td:
        req, resp, mdir = Path(td) / "request.json", Path(td) / "response.json", Path(td) / "masks"
        req.write_text(json.dumps({"mode": "portrait", "images": [str(Path(p).resolve()) for p in image_paths],
                                   "mask_dir": str(mdir), "min_detection_confidence": float(min_detection_confidence)}))
        try:
            proc = subprocess.run([str(py), str(worker), str(req), str(resp)], capture_output=True, text=True,
                                  timeout=timeout_s, env={**os.environ, "PYTHONNOUSERSITE": "1"})
        except subprocess.TimeoutExpired as e:
            raise ValueError(f"{worker}: MediaPipe portrait worker ran past {timeout_s:.0f} s on {len(image_paths)} "
                             f"images (PortraitConfig key 'timeout_s')") from e
        if proc.returncode != 0 or not resp.is_file():
            raise ValueError(f"{worker}: MediaPipe portrait worker failed in {py} (exit {proc.returncode}): "
                             f"{proc.stderr.strip()[-800:]}")
        out = json.loads(resp.read_text())
        cues = []
        for path, rec in zip(image_paths, out["views"]):
            if rec.get("error"):
                raise ValueError(f"{path}: {rec['error']} (MediaPipe portrait worker)")
            read = lambda p: None if p is None else cv2.imread(p, cv2.IMREAD_GRAYSCALE).astype(np.float32) / 255.0  # noqa: E731
            cues.append(PortraitCues(
                selfie=read(rec["selfie"]), pose_seg=read(rec.get("pose_seg")),
                points=None if not rec["has_face"] else np.asarray(rec["points"], np.float64),
                pose=None if rec.get("pose") is None else np.asarray(rec["pose"], np.float64),
                contours=out["contours"]))
    return cues, str(out.get("mediapipe"))


def portrait_probs(image: np.ndarray, cues: PortraitCues, hair_prob: np.ndarray, cfg: PortraitConfig,
                   view: str = "?") -> tuple[np.ndarray, np.ndarray, dict]:
    """(hair, person) probabilities (H, W) float32 of one view and a record of what was done.

    Args:
        image: (H, W, 3) uint8 RGB. cues: the worker's output for this view.
        hair_prob: (H, W) the network's hair probability at the image's size.
    """
    h, w = image.shape[:2]
    pp = cues.person_prob(cfg.person_source)
    if pp.shape != (h, w) or hair_prob.shape != (h, w):
        raise ValueError(f"view {view}: person map {pp.shape} / hair map {hair_prob.shape} differ from the image "
                         f"{(h, w)}")
    r = cfg.refine
    person = pp > r.person_threshold
    if cues.points is None:
        log.warning("masks: view %s: MediaPipe found no face; person-only fallback (hair = the network's probability "
                    "inside the person, no face / head region / colour model)", view)
        hair = np.where(person, hair_prob, 0.0).astype(np.float32)
        return hair, pp.astype(np.float32), {"view": view, "face": False, "fallback": "person-only"}
    geo = face_geometry(cues.points, cues.contours)
    core, forehead = face_regions((h, w), cues.points, cues.contours, geo)
    region = head_region((h, w), geo, cues.pose, r)
    hair, info = refine_hair(image, person, hair_prob, core, forehead, region, geo, r)
    person_p = np.maximum(pp, hair).astype(np.float32)
    person_p[core] = np.maximum(person_p[core], 1.0)  # the face is person even where segmentation misses it
    info.update(view=view, face=True, face_width_px=round(geo.width, 1), face_height_px=round(geo.height, 1),
                shoulders=bool(cues.pose is not None and np.all(cues.pose[[11, 12], 2] > 0.5)))
    return hair, person_p, info


class PortraitBackend:
    """``portrait`` backend for :func:`hairlib.preprocess.masks.compute_masks_dir`: runs the
    MediaPipe worker once on every view of the scene, then per view the network and the refinement."""

    name = "portrait"

    def __init__(self, scene_dir: str | Path, model_path: str | Path, *, venv: str | Path | None = None,
                 device: str = "cpu", config: PortraitConfig | dict | None = None) -> None:
        from hairlib.preprocess.mask_common import list_view_images
        from hairlib.preprocess.mask_learned import LearnedBackend

        cfg = config if isinstance(config, PortraitConfig) else _config_from_dict(config or {})
        cfg.validate()
        self.cfg = cfg
        self.net = LearnedBackend(model_path, device)
        views = list_view_images(scene_dir)
        self.names = [n for n, _ in views]
        cues, self.mediapipe_version = run_portrait_worker([p for _, p in views], venv=venv,
                                                           min_detection_confidence=cfg.min_detection_confidence,
                                                           timeout_s=cfg.timeout_s)
        self.cues = dict(zip(self.names, cues))
        self.records: dict[str, dict] = {}

    @property
    def fallback_views(self) -> list[str]:
        """Views where no face was found (person-only fallback)."""
        return sorted(v for v, c in self.cues.items() if c.points is None)

    def predict(self, image: np.ndarray, view: str) -> tuple[np.ndarray, np.ndarray]:
        """(hair, person) probabilities of view ``view`` at the image's size."""
        if view not in self.cues:
            raise ValueError(f"view {view}: not among the scene's images seen by the MediaPipe worker")
        hair_net, _ = self.net.predict(image, view)
        hair, person, info = portrait_probs(image, self.cues[view], hair_net, self.cfg, view)
        self.records[view] = info
        return hair, person


def _config_from_dict(d: dict) -> PortraitConfig:
    d = dict(d)
    known = set(PortraitConfig.__dataclass_fields__)
    bad = set(d) - known
    if bad:
        raise ValueError(f"preprocess/masks_portrait.py: unknown portrait option(s) {sorted(bad)}; known {sorted(known)}")
    if isinstance(d.get("refine"), dict):
        rk = set(RefineConfig.__dataclass_fields__)
        if set(d["refine"]) - rk:
            raise ValueError(f"preprocess/masks_portrait.py: unknown key(s) {sorted(set(d['refine']) - rk)} under "
                             f"'refine'; known {sorted(rk)}")
        d["refine"] = RefineConfig(**d["refine"])
    return PortraitConfig(**d)
