"""Geometry and colour refinement of the ``portrait`` mask backend (``masks_portrait``).

All maps are (H, W) in image pixels (u = column right, v = row down, pixel centres at
integers, as :mod:`hairlib.preprocess.landmarks`). Inputs per view: the person probability
(MediaPipe's selfie / pose segmentation), the 478-point face mesh, optionally the 33 BlazePose
points (shoulders 11 and 12), and the learned network's hair probability.

* :func:`face_regions`: from the face mesh, the *face core* (the face oval below the eyebrow
  line, plus eyes and lips: skin that is never hair) and the *forehead* (the oval above the
  brows, where a fringe may lie: probably skin, decided by colour).
* :func:`head_region`: where hair may be: an ellipse around the face reaching ``top_frac``
  face heights above the forehead and ``side_frac`` face widths beside the face centre, plus
  a band below it down to the shoulders (long hair), the pose shoulders' row + ``below_shoulder``
  face heights when they are seen, else ``below_chin`` face heights under the chin.
* :func:`refine_hair`: GrabCut (OpenCV; a colour GMM per class on the image) seeded inside the
  person and the head region: *sure hair* = person pixels above the forehead line (the crown:
  hair on anyone who is not bald or wearing a hat), eroded from the silhouette; *probable
  hair* = the network's hair probability > 0.5 elsewhere in the head region, outside the face
  core; *probable non-hair* = the rest of the head region in the person, and the forehead;
  *sure non-hair* = outside the person or the region, and the face core. The cut is then
  smoothed by a guided filter (cv2.ximgproc) on the image, giving a soft hair map; only the
  cut's pieces connected to the crown seeds are kept (``keep_connected``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class RefineConfig:
    """Head region and colour-model settings (lengths in face heights / widths)."""

    top_frac: float = 0.8
    """Head ellipse reaches this many face heights above the forehead top (mesh point 10)."""
    side_frac: float = 1.15
    """Head ellipse half-width, in face widths, about the face centre."""
    below_shoulder: float = 0.6
    """Long-hair band ends this many face heights below the pose shoulders' row."""
    below_chin: float = 1.0
    """... or this many below the chin when no shoulders are seen."""
    crown_margin: float = 0.08
    """Sure-hair seeds start this many face heights above the forehead line."""
    seed_erode_px: int = 3
    """Sure-hair seeds keep this distance (pixels) from the person's silhouette."""
    grabcut_iters: int = 5
    """GrabCut iterations (0 = no colour refinement: the seeds' probable-hair label)."""
    net_seed: float = 0.5
    """Network hair probability above which a pixel seeds *probable hair*."""
    keep_connected: bool = True
    """Keep only the cut's hair components that touch the sure-hair (crown) seeds: hair hangs
    from the scalp, while dark collars, eyebrows or backdrop pieces the colour model takes for
    hair lie apart from it (all components are kept when there are no crown seeds)."""
    guided_radius: int = 4
    """Guided-filter radius in pixels (0 = binary cut)."""
    guided_eps: float = 1e-3
    """Guided-filter regulariser (image in [0, 1])."""
    person_threshold: float = 0.5
    """Person probability above which a pixel is person."""


# MediaPipe face mesh points used for geometry.
FOREHEAD_TOP, CHIN, LEFT_CHEEK, RIGHT_CHEEK = 10, 152, 234, 454


def chain_polygon(edges: list[tuple[int, int]] | np.ndarray) -> list[int]:
    """Order a closed contour given as unordered edge pairs (MediaPipe's FACEMESH_* sets) into a
    vertex cycle. Raises ValueError when the edges are not one simple cycle."""
    e = [tuple(int(v) for v in ab) for ab in edges]
    if len(e) < 3:
        raise ValueError(f"preprocess/portrait_refine.py chain_polygon: need >= 3 edges, got {len(e)}")
    nbr: dict[int, list[int]] = {}
    for a, b in e:
        nbr.setdefault(a, []).append(b)
        nbr.setdefault(b, []).append(a)
    if any(len(v) != 2 for v in nbr.values()):
        raise ValueError("preprocess/portrait_refine.py chain_polygon: edges are not a single closed cycle")
    start = min(nbr)
    order, prev, cur = [start], None, start
    while True:
        nxt = nbr[cur][0] if nbr[cur][0] != prev else nbr[cur][1]
        if nxt == start:
            break
        order.append(nxt)
        prev, cur = cur, nxt
        if len(order) > len(nbr):
            raise ValueError("preprocess/portrait_refine.py chain_polygon: contour does not close")
    if len(order) != len(nbr):
        raise ValueError("preprocess/portrait_refine.py chain_polygon: edges form more than one cycle")
    return order


def _fill(shape: tuple[int, int], pts: np.ndarray) -> np.ndarray:
    m = np.zeros(shape, np.uint8)
    cv2.fillPoly(m, [np.round(pts).astype(np.int32).reshape(-1, 1, 2)], 1)
    return m.astype(bool)


@dataclass
class FaceGeometry:
    """Face measures of one view, pixels: oval (K, 2) polygon, centre (2,), width, height, top row
    of the forehead (point 10), chin row, brow row (mean of the eyebrow points)."""

    oval: np.ndarray
    center: np.ndarray
    width: float
    height: float
    top: float
    chin: float
    brow: float


def face_geometry(points: np.ndarray, contours: dict[str, list]) -> FaceGeometry:
    """Face measures from the (478 or 468, 2+) mesh points and the worker's contour edge lists."""
    p = np.asarray(points, np.float64)[:, :2]
    oval = p[chain_polygon(contours["face_oval"])]
    brows = [i for name in ("left_eyebrow", "right_eyebrow") for ab in contours[name] for i in ab]
    width = float(np.linalg.norm(p[LEFT_CHEEK] - p[RIGHT_CHEEK]))
    height = float(np.linalg.norm(p[FOREHEAD_TOP] - p[CHIN]))
    if not (np.isfinite(width) and np.isfinite(height)) or width < 2 or height < 2:
        raise ValueError(f"preprocess/portrait_refine.py face_geometry: degenerate face ({width:.1f} x {height:.1f} px)")
    return FaceGeometry(oval=oval, center=oval.mean(0), width=width, height=height, top=float(p[FOREHEAD_TOP, 1]),
                        chin=float(p[CHIN, 1]), brow=float(p[sorted(set(brows)), 1].mean()))


def face_regions(shape: tuple[int, int], points: np.ndarray, contours: dict[str, list],
                 geo: FaceGeometry | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(face_core, forehead), (H, W) bool each: the oval below the brow row plus the eyes and
    lips (never hair), and the oval above the brow row (maybe under a fringe)."""
    geo = geo or face_geometry(points, contours)
    p = np.asarray(points, np.float64)[:, :2]
    oval = _fill(shape, geo.oval)
    rows = np.arange(shape[0])[:, None]
    core = oval & (rows >= geo.brow)
    for name in ("left_eye", "right_eye", "lips"):
        core |= _fill(shape, p[chain_polygon(contours[name])]) if _is_cycle(contours[name]) else False
    return core, oval & ~core


def _is_cycle(edges) -> bool:
    try:
        chain_polygon(edges)
        return True
    except ValueError:
        return False


def head_region(shape: tuple[int, int], geo: FaceGeometry, pose: np.ndarray | None, cfg: RefineConfig) -> np.ndarray:
    """(H, W) bool: where this view's hair may lie (module docstring)."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    cx, fw, fh = float(geo.center[0]), geo.width, geo.height
    top = geo.top - cfg.top_frac * fh
    cy = 0.5 * (top + geo.chin)
    a, b = cfg.side_frac * fw, max(0.5 * (geo.chin - top), 1.0)
    region = ((xx - cx) / a) ** 2 + ((yy - cy) / b) ** 2 <= 1.0
    bottom = geo.chin + cfg.below_chin * fh
    if pose is not None:
        sh = np.asarray(pose, np.float64)[[11, 12]]
        if np.all(np.isfinite(sh)) and np.all(sh[:, 2] > 0.5):
            bottom = max(geo.chin, float(sh[:, 1].mean())) + cfg.below_shoulder * fh
    region |= (np.abs(xx - cx) <= a) & (yy >= cy) & (yy <= bottom)
    return region


def refine_hair(image: np.ndarray, person: np.ndarray, hair_prob: np.ndarray, face_core: np.ndarray,
                forehead: np.ndarray, region: np.ndarray, geo: FaceGeometry,
                cfg: RefineConfig | None = None) -> tuple[np.ndarray, dict]:
    """Soft hair map (H, W) float32 in [0, 1] and a record of the seeds (pixel counts).

    Args:
        image: (H, W, 3) uint8 RGB. person: (H, W) bool. hair_prob: (H, W) network hair
            probability. face_core, forehead, region: (H, W) bool from :func:`face_regions`
            and :func:`head_region`. geo: the view's face measures.
    """
    cfg = cfg or RefineConfig()
    h, w = person.shape
    rows = np.arange(h)[:, None]
    allowed = person & region & ~face_core
    inner = cv2.erode(person.astype(np.uint8), np.ones((2 * cfg.seed_erode_px + 1,) * 2, np.uint8)).astype(bool)
    crown_line = geo.top - cfg.crown_margin * geo.height
    sure = allowed & inner & (rows < crown_line) & ~forehead
    probable = allowed & (hair_prob > cfg.net_seed) & ~sure & ~forehead
    gc = np.full((h, w), cv2.GC_BGD, np.uint8)
    gc[allowed] = cv2.GC_PR_BGD
    gc[forehead & allowed] = cv2.GC_PR_BGD
    gc[probable] = cv2.GC_PR_FGD
    gc[sure] = cv2.GC_FGD
    info = {"sure_hair_px": int(sure.sum()), "probable_hair_px": int(probable.sum()), "allowed_px": int(allowed.sum()),
            "colour_model": "grabcut" if cfg.grabcut_iters > 0 else "none"}
    n_fg = int(sure.sum() + probable.sum())
    n_bg = int((gc == cv2.GC_BGD).sum() + (gc == cv2.GC_PR_BGD).sum())
    if cfg.grabcut_iters > 0 and n_fg >= 20 and n_bg >= 20:
        ys, xs = np.nonzero(allowed)
        m = int(round(0.15 * geo.height)) + 2
        y0, y1 = max(0, ys.min() - m), min(h, ys.max() + m + 1)
        x0, x1 = max(0, xs.min() - m), min(w, xs.max() + m + 1)
        sub = np.ascontiguousarray(gc[y0:y1, x0:x1])
        bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
        bgr = np.ascontiguousarray(image[y0:y1, x0:x1, ::-1])
        cv2.grabCut(bgr, sub, None, bgd, fgd, int(cfg.grabcut_iters), cv2.GC_INIT_WITH_MASK)
        gc[y0:y1, x0:x1] = sub
    else:
        info["colour_model"] = "none (too few seeds)" if cfg.grabcut_iters > 0 else "none"
    cut = ((gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)) & allowed
    if cfg.keep_connected and sure.any():
        n, lab = cv2.connectedComponents(cut.astype(np.uint8), connectivity=8)
        keep = np.zeros(n, bool)
        keep[np.unique(lab[sure & cut])] = True
        keep[0] = False
        info["dropped_components_px"] = int((cut & ~keep[lab]).sum())
        cut = keep[lab]
    soft = cut.astype(np.float32)
    if cfg.guided_radius > 0 and cut.any():
        guide = image.astype(np.float32) / 255.0
        soft = cv2.ximgproc.guidedFilter(guide, soft, int(cfg.guided_radius), float(cfg.guided_eps))
        soft = np.where(allowed, np.clip(soft, 0, 1), 0).astype(np.float32)
    info["hair_px"] = int((soft > 0.5).sum())
    return soft, info
