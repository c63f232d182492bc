"""One metric frame for Stage I and later: a subject's scene and head fit, in metres.

Video scenes stay in SfM units on disk (``colmap`` writes them once; ``scene.json``
``"scene_units": "sfm"``); the factor to metres is the head fit's, ``scene_to_metres`` f in
``results/{subject}/head/transform.json`` (:func:`hairlib.head.scene_to_metres`; 1 for metric
scenes). Stage I and II do not rescale anything themselves: they read

* :func:`load_metric_scene` -- the scene with every length multiplied by f, in the scene's world
  frame (same origin and axes): camera translations ``t`` (so centres and depths scale; K, R and
  every pixel projection are unchanged), ``scale_mat``'s scale and translation (the bounding
  sphere), and the ground-truth files' coordinates (``meta["gt_scale"] = f``: multiply points
  read from ``gt_bust`` / ``gt_strands`` / ``gt/head.npz`` by it, :func:`gt_to_metric`);
  ``meta["scene_to_metres"] = f`` and ``meta["scene_units"] = "m"`` record it, and the masks are
  the ``masks`` rule's (``masks_dir``), never the scene's own;
* :func:`metric_head` -- the fitted head and scalp meshes in metres (same frame).

X_metres = f X_scene for points; a camera (K, R, t) becomes (K, R, f t).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hairlib.head.transform import read_transform
from hairlib.io.scene_types import Camera, Scene


def scale_scene(scene: Scene, factor: float) -> Scene:
    """A copy of ``scene`` with every length multiplied by ``factor`` (module docstring): camera
    translations, ``scale_mat`` scale and translation; ``meta["gt_scale"]`` multiplied too."""
    f = float(factor)
    if not (np.isfinite(f) and f > 0):
        raise ValueError(f"geometry/metric.py scale_scene: factor must be finite and > 0, got {factor!r}")
    cams = [Camera(K=np.array(c.K, np.float64), R=np.array(c.R, np.float64), t=f * np.asarray(c.t, np.float64),
                   width=int(c.width), height=int(c.height)) for c in scene.cameras]
    S = np.diag([f, f, f, 1.0]) @ np.asarray(scene.scale_mat, np.float64)
    meta = copy.deepcopy(scene.meta or {})
    meta["gt_scale"] = float(meta.get("gt_scale", 1.0)) * f
    return Scene(names=list(scene.names), cameras=cams, image_paths=list(scene.image_paths),
                 hair_mask_paths=scene.hair_mask_paths, bust_mask_paths=scene.bust_mask_paths, scale_mat=S,
                 gt_strands=scene.gt_strands, gt_bust=scene.gt_bust, root=scene.root, meta=meta)


def _masks_of(scene: Scene, masks_dir: str | Path | None) -> tuple[list[Path] | None, list[Path] | None, list | None]:
    """hair, bust and person mask paths of every view in the masks rule's folder (checked)."""
    if masks_dir is None:
        return None, None, None
    from hairlib.io.masks import mask_path

    out = []
    for kind in ("hair", "bust", "person"):
        paths = [mask_path(masks_dir, kind, v) for v in scene.names]
        for v, p in zip(scene.names, paths):
            if not p.is_file():
                raise ValueError(f"view {v}: {kind} mask {p} not found (the masks rule writes "
                                 f"{Path(masks_dir) / kind}/NNN.png for every view; rerun it)")
        out.append(paths)
    return out[0], out[1], out[2]


def load_metric_scene(scene_dir: str | Path, head_dir: str | Path, masks_dir: str | Path | None = None) -> Scene:
    """The scene of ``scene_dir`` in metres, with the factor of ``head_dir/transform.json``.

    Args:
        scene_dir: ``results/{subject}/scene`` (any units; ``scene.json`` ``scene_units``).
        head_dir: ``results/{subject}/head`` (its ``transform.json`` holds ``scene_to_metres``).
        masks_dir: ``results/{subject}/masks``: the mask paths of the returned scene point there
            (hair, bust; ``meta["person_mask_paths"]`` person), every view checked; None leaves the
            scene without mask paths (the scene folder's own masks are never used downstream).
    Returns:
        Scene in metres (module docstring): cameras (K, R, f t), scale_mat scaled, meta with
        ``scene_to_metres`` f, ``scene_units`` "m", ``source_scene_units`` and ``gt_scale``.
    Raises:
        ValueError naming the file: unreadable scene or transform.json; units that disagree (a
        metric scene whose transform.json is not 1, or a scene whose scene.json units differ from
        transform.json's); a missing mask.
    """
    from hairlib.io.scene import load_scene

    scene = load_scene(scene_dir)
    info = read_transform(head_dir)
    f = float(info["scene_to_metres"])
    units = (scene.meta or {}).get("scene_units", "m")
    if units != info["scene_units"]:
        raise ValueError(f"{Path(head_dir) / 'transform.json'}: scene_units {info['scene_units']!r} but "
                         f"{Path(scene_dir) / 'scene.json'} says {units!r} (the head fit is of another scene; rerun it)")
    if units == "m" and f != 1.0:
        raise ValueError(f"{Path(head_dir) / 'transform.json'}: a metric scene needs scene_to_metres 1, got {f}")
    out = scale_scene(scene, f)
    hair, bust, person = _masks_of(scene, masks_dir)
    out.hair_mask_paths, out.bust_mask_paths = hair, bust
    out.meta.pop("person_mask_paths", None)
    if person is not None:
        out.meta["person_mask_paths"] = person
    out.meta.update({"scene_to_metres": f, "source_scene_units": units, "scene_units": "m",
                     "metric_frame": "X_metres = scene_to_metres * X_scene (scene world origin and axes); "
                                     "cameras (K, R, scene_to_metres * t); gt files: multiply by gt_scale"})
    return out


def gt_to_metric(scene: Scene, points: np.ndarray) -> np.ndarray:
    """(..., 3) points read from a ground-truth file of ``scene`` (its source units) -> the frame of a
    scene from :func:`load_metric_scene` (metres), float64."""
    return np.asarray(points, dtype=np.float64) * float((scene.meta or {}).get("gt_scale", 1.0))


@dataclass
class MetricHead:
    """The fitted head of ``results/{subject}/head`` in metres (scene world frame).

    Attributes:
        vertices: (V, 3) float64 head/bust vertices, metres; faces: (F, 3) int64.
        scalp_vertices: (Vs, 3) float64, metres; scalp_faces: (Fs, 3) int64; scalp_uv: (Vs, 2) in [0, 1].
        scene_to_metres: the factor applied.
    """

    vertices: np.ndarray
    faces: np.ndarray
    scalp_vertices: np.ndarray
    scalp_faces: np.ndarray
    scalp_uv: np.ndarray
    scene_to_metres: float


def metric_head(head_dir: str | Path) -> MetricHead:
    """head.obj and scalp_uv.npz of ``head_dir`` (scene units) times ``scene_to_metres``.

    Raises:
        ValueError naming the file: missing or unreadable head.obj, scalp_uv.npz or transform.json.
    """
    from hairlib.io.meshes import read_mesh

    head_dir = Path(head_dir)
    f = float(read_transform(head_dir)["scene_to_metres"])
    mesh = read_mesh(head_dir / "head.obj")
    p = head_dir / "scalp_uv.npz"
    if not p.is_file():
        raise ValueError(f"{p}: not found (the head rule writes it; rerun the head fit)")
    try:
        with np.load(p, allow_pickle=False) as z:
            sv, sf, suv = np.asarray(z["vertices"], np.float64), np.asarray(z["faces"], np.int64), np.asarray(z["uv"])
    except Exception as e:  # noqa: BLE001 - zip / key errors come in many types
        raise ValueError(f"{p}: not a readable scalp file with vertices, faces, uv ({e})") from e
    return MetricHead(np.asarray(mesh.vertices, np.float64) * f, np.asarray(mesh.faces, np.int64), sv * f, sf, suv, f)
