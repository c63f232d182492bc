"""68-point iBUG facial landmarks per view, with per-point confidence and face-less views marked
(the :class:`~hairlib.io.landmarks.Landmarks` container and its files are in :mod:`hairlib.io.landmarks`).

Pixel convention: the scene cameras' (OpenCV, pixel centres at integer coordinates, (0, 0)
the centre of the top-left pixel). iBUG order: 0-16 jaw from the subject's right (image left
in a frontal photo), 17-21 / 22-26 right / left brow, 27-35 nose, 36-41 / 42-47 right / left
eye, 48-59 outer and 60-67 inner lips.

Backends (``detect_landmarks_dir(..., backend=...)``):

* ``provided``: one file per view in ``landmarks_dir``: ``NNN.txt`` with 68 lines
  ``x y [conf]`` (pixels; conf defaults to 1) or ``NNN.npy`` (68, 2) / (68, 3); a missing
  file means "no face in this view".
* ``synthetic``: the ground truth of a synthetic subject (``gt/head.npz`` key
  ``landmarks3d``) projected with the scene cameras, plus Gaussian pixel noise
  (``noise_px``, ``seed``). A point gets confidence 0 when it is behind the camera, outside
  the image, or self-occluded (a ray from it to the camera centre hits ``gt/bust.obj``,
  embree ray casting); a view with fewer than ``min_visible`` visible points has no face
  (a detector would not find one there either).
* ``mediapipe``: MediaPipe 0.10.21 face mesh, run by ``mp_worker.py`` with the interpreter
  of a separate venv (``venv`` option, else ``$HAIRLIB_MEDIAPIPE_VENV``, else
  ``.venv-mediapipe``), mapped to iBUG-68 by :data:`MEDIAPIPE_TO_IBUG68`; confidence 1 for
  every point of a detected face (the legacy face-mesh API reports none per point).
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from hairlib.io.landmarks import (  # noqa: F401 - the container lives in io, re-exported here
    CONTOURS, NPZ_FILE, NUM_LANDMARKS, Landmarks, landmarks_preview, load_landmarks, save_landmarks,
)

log = logging.getLogger("hairlib.landmarks")

#: MediaPipe face-mesh vertex for each iBUG-68 point (the community-standard correspondence:
#: jaw 17, brows 5 + 5, nose bridge 4 + base 5, eyes 6 + 6, outer lips 12, inner lips 8). The
#: jaw points are fixed mesh vertices near the cheek contour, not a true occluding contour.
MEDIAPIPE_TO_IBUG68: tuple[int, ...] = (
    162, 234, 93, 58, 172, 136, 149, 148, 152, 377, 378, 365, 397, 288, 323, 454, 389,  # jaw 0-16
    71, 63, 105, 66, 107, 336, 296, 334, 293, 301,  # right brow 17-21, left brow 22-26
    168, 197, 5, 4, 75, 97, 2, 326, 305,  # nose bridge 27-30, nose base 31-35
    33, 160, 158, 133, 153, 144, 362, 385, 387, 263, 373, 380,  # right eye 36-41, left eye 42-47
    61, 39, 37, 0, 267, 269, 291, 405, 314, 17, 84, 181,  # outer lips 48-59
    78, 82, 13, 312, 308, 317, 14, 87,  # inner lips 60-67
)


# -------------------------------------------------------------- backends


def read_provided(landmarks_dir: str | Path, names: list[str]) -> Landmarks:
    """Backend ``provided``: ``NNN.txt`` (68 lines ``x y [conf]``) or ``NNN.npy`` per view; missing = no face."""
    folder = Path(landmarks_dir)
    if not folder.is_dir():
        raise ValueError(f"{folder}: landmarks folder not found (backend 'provided')")
    V = len(names)
    pts, conf, face = np.full((V, NUM_LANDMARKS, 2), np.nan), np.zeros((V, NUM_LANDMARKS)), np.zeros(V, bool)
    for i, name in enumerate(names):
        txt, npy = folder / f"{name}.txt", folder / f"{name}.npy"
        if txt.is_file():
            rows = []
            for ln, line in enumerate(txt.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
                if not line.strip() or line.lstrip().startswith("#"):
                    continue
                try:
                    vals = [float(x) for x in line.replace(",", " ").split()]
                except ValueError as exc:
                    raise ValueError(f"{txt}: line {ln}: not numbers ({line.strip()!r})") from exc
                if len(vals) not in (2, 3):
                    raise ValueError(f"{txt}: line {ln}: expected 'x y [conf]', got {len(vals)} values")
                rows.append(vals + [1.0] * (3 - len(vals)))
            a = np.array(rows, dtype=np.float64).reshape(-1, 3)
            src = txt
        elif npy.is_file():
            try:
                a = np.load(npy, allow_pickle=False).astype(np.float64)
            except Exception as exc:  # noqa: BLE001
                raise ValueError(f"{npy}: not a readable .npy ({exc})") from exc
            if a.ndim == 2 and a.shape[1] == 2:
                a = np.concatenate([a, np.ones((len(a), 1))], 1)
            src = npy
        else:
            log.info("landmarks: view %s: no file in %s, marked as without a face", name, folder)
            continue
        if a.shape != (NUM_LANDMARKS, 3):
            raise ValueError(f"{src}: view {name}: expected 68 points (x y [conf]), got array {a.shape}")
        if not np.all(np.isfinite(a)) or a[:, 2].min() < 0 or a[:, 2].max() > 1:
            raise ValueError(f"{src}: view {name}: non-finite values or confidence outside [0, 1]")
        pts[i], conf[i], face[i] = a[:, :2], a[:, 2], bool(np.any(a[:, 2] > 0))
    return Landmarks(pts, conf, face, list(names), "provided")


def synthetic_landmarks(scene, *, noise_px: float = 2.0, seed: int = 0, min_visible: int = 34,
                        occlusion_tol: float = 2e-3) -> Landmarks:
    """Backend ``synthetic``: projected ``gt/head.npz`` landmarks (module docstring).

    Args:
        scene: a :class:`hairlib.io.scene_types.Scene` of a synthetic subject (``scene.root``
            holds ``gt/head.npz`` and ``gt/bust.obj``).
        noise_px: standard deviation of the Gaussian noise per pixel coordinate.
        seed: noise seed.
        min_visible: fewest visible points for a view to count as having a face.
        occlusion_tol: metres; a hit closer than this to the landmark does not occlude it.
    """
    import trimesh

    from hairlib.io.meshes import read_mesh

    root = Path(scene.root) if scene.root is not None else None
    gt = root / "gt" / "head.npz" if root is not None else None
    if gt is None or not gt.is_file():
        raise ValueError(f"{gt}: backend 'synthetic' needs a synthetic subject's gt/head.npz")
    with np.load(gt, allow_pickle=False) as z:
        if "landmarks3d" not in z.files:
            raise ValueError(f"{gt}: missing key 'landmarks3d'")
        X = np.asarray(z["landmarks3d"], dtype=np.float64)
    if X.shape != (NUM_LANDMARKS, 3):
        raise ValueError(f"{gt}: key 'landmarks3d': expected (68, 3), got {X.shape}")
    bust = root / "gt" / "bust.obj"
    mesh = read_mesh(bust) if bust.is_file() else None
    if mesh is None:
        log.warning("landmarks: %s missing; self-occlusion is not tested", bust)
    elif not isinstance(mesh, trimesh.Trimesh):
        raise ValueError(f"{bust}: expected a triangle mesh")
    if noise_px < 0 or not np.isfinite(noise_px):
        raise ValueError(f"backend 'synthetic': noise_px must be >= 0, got {noise_px}")
    rng = np.random.default_rng(seed)
    V = scene.num_views
    pts, conf, face = np.full((V, NUM_LANDMARKS, 2), np.nan), np.zeros((V, NUM_LANDMARKS)), np.zeros(V, bool)
    for i, cam in enumerate(scene.cameras):
        uv, z = cam.project(X)
        vis = (z > 1e-6) & (uv[:, 0] >= -0.5) & (uv[:, 0] <= cam.width - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= cam.height - 0.5)
        if mesh is not None and vis.any():
            d = cam.center - X
            dist = np.linalg.norm(d, axis=1)
            d /= dist[:, None]
            origins = X + occlusion_tol * d
            hit = mesh.ray.intersects_any(origins[vis], d[vis])
            vis[np.flatnonzero(vis)[hit]] = False
        noisy = uv + rng.normal(0.0, noise_px, uv.shape)
        if vis.sum() >= min_visible:
            pts[i], conf[i], face[i] = noisy, vis.astype(np.float64), True
    return Landmarks(pts, conf, face, list(scene.names), "synthetic")


def mediapipe_venv_python(venv: str | Path | None = None) -> Path:
    """The interpreter of the MediaPipe venv (option, ``$HAIRLIB_MEDIAPIPE_VENV``, ``.venv-mediapipe``)."""
    root = Path(venv or os.environ.get("HAIRLIB_MEDIAPIPE_VENV") or ".venv-mediapipe")
    py = root / ("Scripts/python.exe" if sys.platform == "win32" else "bin/python")
    if not py.is_file():
        raise ValueError(f"{root}: config key 'venv' of the 'mediapipe' landmark backend: no Python interpreter at {py} "
                         f"(create it: python3.11 -m venv {root} && {root}/bin/pip install mediapipe==0.10.21)")
    return py


def detect_mediapipe(image_paths: list[Path], names: list[str], *, venv: str | Path | None = None,
                     min_detection_confidence: float = 0.5, timeout_s: float = 600.0) -> Landmarks:
    """Backend ``mediapipe``: run ``mp_worker.py`` in the MediaPipe venv and map 478 -> 68 points."""
    py = mediapipe_venv_python(venv)
    worker = Path(__file__).with_name("mp_worker.py")
    with tempfile.TemporaryDirectory(prefix="hairlib_mp_") as td:
        req, resp = Path(td) / "request.json", Path(td) / "response.json"
        req.write_text(json.dumps({"images": [str(Path(p).resolve()) for p in image_paths],
                                   "min_detection_confidence": float(min_detection_confidence),
                                   "refine_landmarks": True}))
        proc = subprocess.run([str(py), str(worker), str(req), str(resp)], capture_output=True, text=True,
                              timeout=timeout_s, env={**os.environ, "PYTHONNOUSERSITE": "1"})
        if proc.returncode != 0 or not resp.is_file():
            raise ValueError(f"{worker}: MediaPipe worker failed in {py} (exit {proc.returncode}): "
                             f"{proc.stderr.strip()[-800:]}")
        out = json.loads(resp.read_text())
    V = len(names)
    pts, conf, face = np.full((V, NUM_LANDMARKS, 2), np.nan), np.zeros((V, NUM_LANDMARKS)), np.zeros(V, bool)
    for i, (name, rec) in enumerate(zip(names, out["views"])):
        if rec.get("error"):
            raise ValueError(f"{rec['image']}: view {name}: {rec['error']}")
        if not rec["has_face"]:
            log.warning("landmarks: view %s: MediaPipe found no face in %s", name, rec["image"])
            continue
        mesh_pts = np.asarray(rec["points"], dtype=np.float64)
        pts[i], conf[i], face[i] = mesh_pts[list(MEDIAPIPE_TO_IBUG68), :2], 1.0, True
    lmk = Landmarks(pts, conf, face, list(names), "mediapipe")
    lmk.mediapipe_version = out.get("mediapipe")  # type: ignore[attr-defined]
    return lmk


def detect_landmarks_dir(scene_dir: str | Path, out_dir: str | Path, backend: str = "synthetic", *,
                         previews: bool = True, **opts) -> Landmarks:
    """Landmarks of every view of a scene folder, written to ``out_dir``.

    Args:
        backend: ``provided`` (opts: ``landmarks_dir``), ``synthetic`` (opts: ``noise_px``,
            ``seed``, ``min_visible``), ``mediapipe`` (opts: ``venv``, ``min_detection_confidence``).
        previews: also write ``NNN.png`` overlays.
    Outputs:
        ``landmarks.npz``, ``NNN.json`` per view, ``NNN.png`` previews.
    """
    from hairlib.io.images import read_image, write_image
    from hairlib.io.scene import load_scene

    scene = load_scene(scene_dir)
    if backend == "provided":
        if "landmarks_dir" not in opts:
            raise ValueError("backend 'provided': config key 'landmarks_dir' (the folder of NNN.txt / NNN.npy) missing")
        lmk = read_provided(opts.pop("landmarks_dir"), scene.names, **opts)
    elif backend == "synthetic":
        lmk = synthetic_landmarks(scene, **opts)
    elif backend == "mediapipe":
        lmk = detect_mediapipe(scene.image_paths, scene.names, **opts)
    else:
        raise ValueError(f"config key 'landmarks.backend': {backend!r} is not one of provided, synthetic, mediapipe")
    for i in np.flatnonzero(~lmk.has_face):
        log.warning("landmarks: view %s: no face", lmk.names[i])
    save_landmarks(out_dir, lmk)
    if previews:
        for i, p in enumerate(scene.image_paths):
            img = read_image(p)
            if lmk.has_face[i]:
                img = landmarks_preview(img, lmk.points[i], lmk.confidence[i])
            write_image(Path(out_dir) / f"{lmk.names[i]}.png", img)
    return lmk
