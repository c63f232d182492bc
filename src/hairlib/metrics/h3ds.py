"""The H3DS evaluation protocol, computed by the dataset authors' toolkit ``h3ds`` (``h3ds.numeric``).

Protocol (``h3ds.H3DS.evaluate_scene`` of h3ds 0.4.0, run here on hairlib's own inputs so no
dataset download or toolkit config is needed):

1. coarse alignment of the prediction on the six landmarks :data:`H3DS_LANDMARKS`
   (``perform_alignment``: Procrustes from predicted to ground-truth landmark vertices);
2. ICP of the ground truth's face region onto the prediction (``perform_icp``), the prediction
   then moved by the inverse;
3. ``unidirectional_chamfer_distance`` both ways (ground truth -> prediction and prediction ->
   ground truth, vertex to nearest vertex), in millimetres, over the face region (ground truth cut
   to ``regions/face.txt``) and over the full head.

The toolkit's alignment and ICP both fit a similarity (``trimesh.registration.procrustes`` with its
default ``scale=True``), so a uniformly scaled prediction scores about 0; ``scale=False`` gives the
rigid variant, under which a prediction scaled by 1 % about its centre is off by 1 % of each
vertex's distance from it.

Frames and units: the prediction comes in the scene's world frame in metres (hairlib's
``coarse/hair.ply`` + ``coarse/bust.ply``), which for an H3DS subject is the H3DS world frame / 1000
(:mod:`hairlib.io.h3ds`); it is multiplied by 1000 before the protocol, which runs in the
dataset's millimetres.

Ground-truth landmarks: a real H3DS ``landmarks.txt`` names the six landmarks; hairlib's synthetic
H3DS subjects (``hairlib synth --layout h3ds``) store the 68 iBUG points ``lmk00`` .. ``lmk67``,
from which the six are derived (:data:`IBUG68_TO_H3DS`: eye-contour centres, nose tip and base,
mouth corners) as the nearest ground-truth vertex.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

_WHERE = "hairlib.metrics.h3ds"
H3DS_LANDMARKS: tuple[str, ...] = ("right_eye", "left_eye", "nose_tip", "nose_base", "right_lips", "left_lips")
#: iBUG-68 indices (0-based) averaged into each H3DS landmark. "right" is the subject's right,
#: as in iBUG (points 36-41 are the subject's right eye).
IBUG68_TO_H3DS: dict[str, tuple[int, ...]] = {
    "right_eye": (36, 37, 38, 39, 40, 41),
    "left_eye": (42, 43, 44, 45, 46, 47),
    "nose_tip": (30,),
    "nose_base": (33,),
    "right_lips": (48,),
    "left_lips": (54,),
}
TIDY_COLUMNS: tuple[str, ...] = ("subject", "method", "region", "chamfer_gt_pred_mm", "chamfer_pred_gt_mm",
                                 "chamfer_mm", "num_gt_vertices", "num_pred_vertices")


@dataclass(frozen=True)
class H3DSEvalConfig:
    """Settings of the protocol (defaults = the toolkit's ``evaluate_scene``)."""

    scale: bool = True
    """Alignment and ICP fit a similarity (the toolkit's default); False: rigid only."""
    icp_iterations: int = 20
    """ICP iterations (trimesh's default, as the toolkit calls it)."""
    icp_threshold: float = 1e-5
    """ICP stops when the mean error changes less than this (mm)."""
    face_region: str = "face"
    """Ground-truth region file (regions/<name>.txt) used for ICP and the face row."""


def _mesh(vertices: np.ndarray, faces: np.ndarray | None):
    from h3ds.mesh import Mesh

    m = Mesh()
    m.vertices = np.asarray(vertices, dtype=np.float64)
    m.faces = np.zeros((0, 3), int) if faces is None else np.asarray(faces, dtype=int)
    return m


def nearest_vertex(vertices: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(P,) index of the vertex nearest to each of (P, 3) points (same units)."""
    from scipy.spatial import cKDTree

    return cKDTree(np.asarray(vertices, np.float64)).query(np.asarray(points, np.float64).reshape(-1, 3))[1]


def six_landmarks(names: list[str], positions: np.ndarray, where: str) -> dict[str, np.ndarray]:
    """The six protocol landmarks (name -> (3,) position) from named landmarks.

    Args:
        names: landmark names (the six H3DS names, or ``lmk00`` .. ``lmk67`` iBUG-68).
        positions: (M, 3) positions in the same order.
        where: file or folder named in errors.
    Raises:
        ValueError naming ``where`` when neither the six names nor the 68 iBUG points are present.
    """
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if set(H3DS_LANDMARKS) <= set(names):
        return {n: pos[names.index(n)] for n in H3DS_LANDMARKS}
    ibug = [f"lmk{k:02d}" for k in range(68)]
    if set(ibug) <= set(names):
        return {n: pos[[names.index(ibug[k]) for k in ids]].mean(0) for n, ids in IBUG68_TO_H3DS.items()}
    raise ValueError(f"{where}: landmarks need the six names {list(H3DS_LANDMARKS)} or the 68 iBUG points "
                     f"lmk00..lmk67; found {names[:8]}{'...' if len(names) > 8 else ''}")


def evaluate_h3ds(
    pred_vertices_mm: np.ndarray,
    pred_landmarks_mm: Mapping[str, np.ndarray],
    gt_vertices_mm: np.ndarray,
    gt_faces: np.ndarray,
    gt_landmarks_mm: Mapping[str, np.ndarray],
    face_ids: np.ndarray,
    config: H3DSEvalConfig = H3DSEvalConfig(),
    *,
    pred_faces: np.ndarray | None = None,
) -> dict[str, dict[str, float]]:
    """The protocol on one prediction (module docstring), all in millimetres, ground-truth frame.

    Args:
        pred_vertices_mm: (N, 3) predicted surface vertices (hair + bust), mm.
        pred_landmarks_mm: the six landmarks of the prediction, name -> (3,) mm; each is snapped to
            its nearest predicted vertex (the toolkit takes landmark vertex ids).
        gt_vertices_mm, gt_faces: (V, 3) ground-truth scan, mm; (F, 3).
        gt_landmarks_mm: the six ground-truth landmarks, name -> (3,) mm (snapped likewise).
        face_ids: (k,) ground-truth vertex ids of the face region.
    Returns:
        {"face": row, "full_head": row}, each row with chamfer_gt_pred_mm, chamfer_pred_gt_mm (means
        of the two unidirectional distances), chamfer_mm (their average), num_gt_vertices,
        num_pred_vertices, and the alignment as ``transform`` ((4, 4) prediction -> ground truth).
    """
    from h3ds.numeric import perform_alignment, perform_icp, transform_mesh, unidirectional_chamfer_distance

    pv, gv = np.asarray(pred_vertices_mm, np.float64), np.asarray(gt_vertices_mm, np.float64)
    if pv.ndim != 2 or pv.shape[1] != 3 or len(pv) < 3 or not np.isfinite(pv).all():
        raise ValueError(f"{_WHERE}: predicted vertices must be finite (N >= 3, 3), got {pv.shape}")
    face_ids = np.asarray(face_ids, dtype=np.int64).reshape(-1)
    if face_ids.size < 3:
        raise ValueError(f"{_WHERE}: the face region has {face_ids.size} vertices (need >= 3)")
    missing = [n for n in H3DS_LANDMARKS if n not in pred_landmarks_mm or n not in gt_landmarks_mm]
    if missing:
        raise ValueError(f"{_WHERE}: landmarks {missing} missing (need {list(H3DS_LANDMARKS)})")
    pred, gt = _mesh(pv, pred_faces), _mesh(gv, gt_faces)
    lm_pred = dict(zip(H3DS_LANDMARKS, nearest_vertex(pv, [pred_landmarks_mm[n] for n in H3DS_LANDMARKS]).tolist()))
    lm_gt = dict(zip(H3DS_LANDMARKS, nearest_vertex(gv, [gt_landmarks_mm[n] for n in H3DS_LANDMARKS]).tolist()))
    if config.scale:
        pred, t_coarse = perform_alignment(pred, gt, lm_pred, lm_gt)
    else:  # the toolkit's perform_alignment with a rigid Procrustes
        import trimesh

        t_coarse, _, _ = trimesh.registration.procrustes(pv[[lm_pred[n] for n in H3DS_LANDMARKS]],
                                                         gv[[lm_gt[n] for n in H3DS_LANDMARKS]],
                                                         reflection=False, scale=False)
        pred = transform_mesh(pred, t_coarse)
    mask = np.zeros(len(gv), bool)
    mask[face_ids] = True
    _, t_icp = perform_icp(gt, pred, mask, max_iterations=config.icp_iterations, threshold=config.icp_threshold,
                           scale=config.scale, reflection=False)
    pred = transform_mesh(pred, np.linalg.inv(t_icp))
    transform = np.linalg.inv(t_icp) @ t_coarse
    out: dict[str, dict[str, float]] = {}
    for region, gt_pts in (("face", gv[face_ids]), ("full_head", gv)):
        d_gp = unidirectional_chamfer_distance(gt_pts, pred.vertices)
        d_pg = unidirectional_chamfer_distance(pred.vertices, gt_pts)
        out[region] = {"chamfer_gt_pred_mm": float(d_gp.mean()), "chamfer_pred_gt_mm": float(d_pg.mean()),
                       "chamfer_mm": float(0.5 * (d_gp.mean() + d_pg.mean())),
                       "num_gt_vertices": int(len(gt_pts)), "num_pred_vertices": int(len(pred.vertices)),
                       "transform": transform.tolist()}
    return out


def load_h3ds_ground_truth(folder: str | Path, face_region: str = "face"):
    """Ground truth of one H3DS-layout subject: (vertices mm (V, 3), faces (F, 3), six landmarks
    name -> (3,) mm, face vertex ids (k,)). Reads through :func:`hairlib.io.h3ds.load_h3ds`.

    Raises:
        ValueError naming the folder when landmarks or the face region are missing.
    """
    from hairlib.io.h3ds import MM_PER_M, load_h3ds
    from hairlib.io.meshes import read_mesh

    scene = load_h3ds(folder)
    h3 = scene.meta["h3ds"]
    mesh = read_mesh(h3["head_mesh"])
    verts_mm = np.asarray(mesh.vertices, np.float64)
    if not h3["landmark_names"]:
        raise ValueError(f"{Path(folder) / 'landmarks.txt'}: missing; the H3DS protocol needs landmarks")
    if face_region not in h3["regions"]:
        raise ValueError(f"{Path(folder) / 'regions' / (face_region + '.txt')}: missing face region "
                         f"(regions: {sorted(h3['regions'])})")
    lm = six_landmarks(list(h3["landmark_names"]), np.asarray(h3["landmarks"]) * MM_PER_M,
                       str(Path(folder) / "landmarks.txt"))
    return verts_mm, np.asarray(mesh.faces), lm, h3["regions"][face_region]


def tidy_rows(result: Mapping[str, Mapping[str, float]], subject: str, method: str) -> list[dict]:
    """Rows of :data:`TIDY_COLUMNS` from :func:`evaluate_h3ds`'s result."""
    return [{"subject": subject, "method": method, "region": region, **{k: row[k] for k in TIDY_COLUMNS[3:]}}
            for region, row in result.items()]
