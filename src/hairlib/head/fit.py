"""Fit the FLAME-layout head to multi-view 2D landmarks (supplement, "FLAME fitting").

As the supplement says: stage 1 optimises the global rotation, translation and scale; stage 2
adds the shape ``betas`` with an L2 regulariser; both with L-BFGS (learning rate 0.5, strong
Wolfe line search), minimising the reprojection error of the visible landmarks over all views:

    L_lmk   = sum_{k, j} c_kj rho(|pi_k(X_j) - u_kj|) / sum_{k, j} c_kj       (pixels^2)
    rho(r)  = delta^2 (sqrt(1 + (r / delta)^2) - 1)                          (pseudo-Huber)
    L_shape = lambda ||beta||^2,  lambda = noise_px^2 / (2 N) by default (MAP with a N(0, 1)
              prior on beta and noise_px Gaussian pixel noise over N observations)
    L_sil   = w_sil / K sum_k (mean_v rho(D_P(pi_k(x_v))) + mean_p rho(min_v |pi_k(x_v) - p|))  (optional, stage 2)

X_j are the model landmarks (``HeadLayer.landmarks``), pi_k the OpenCV projection of view k,
c_kj the landmark confidences (0 = occluded / not detected). The optional silhouette term
is soft and one-sided per part: D_P is the distance transform (pixels) of the person mask
(bust + hair, since hair hides the bust) sampled bilinearly at projected sample vertices, so
mesh parts outside the silhouette are pulled in; the second part pulls the nearest sample
vertex onto each sampled bust-mask pixel, so visible bust is covered. Vertices projecting
outside the image are ignored (the bust is cropped by the frame).

Initialisation (from camera geometry, so the fit converges from scratch in any world frame):
the landmarks are triangulated (confidence-weighted DLT over the views that see them) and the
rest-pose model landmarks are aligned to them by a similarity (Umeyama); with fewer than 6
triangulated points the head is placed at the scene's normalisation-sphere centre, unrotated.

World transform: X_world = s (R (x - J_0) + J_0) + t, R = Rodrigues(rotation) about the root
joint J_0 (FLAME's global rotation), x in the model frame; ``model_to_world`` is that 4x4.

Metric scale (issue #4). The model is in metres, so a model length L is s L in scene units and

    scene_to_metres = 1 / s        (X_metres = scene_to_metres * X_scene)

for a scene in SfM units (``scene.json`` ``"scene_units": "sfm"``, video subjects). The scale is
fitted free in every scene. In a metric scene (synthetic, H3DS, multiview: ``scene_units``
absent or ``"m"``) scene_to_metres is 1 by definition and the fit's s is only reported (with
1 / s as ``head_fit_scene_to_metres``): a free s lets a FLAME-layout template fit a real head of
another size (s absorbs head size, which the 10 shape components of the template do not span),
which is what works today; fixing s = 1 would push the size error into the pose and landmarks.
In an SfM scene the same freedom means scene_to_metres carries the subject's head size relative
to the model's as an error (adult head breadth varies by about +-5%; exact on the synthetic
video, whose head is the template). ``transform.json`` in the head folder holds the factor;
:func:`scene_to_metres`, :func:`points_to_metres` and :func:`strands_to_metres` read and apply it.
"""

from __future__ import annotations

import json
import logging
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from hairlib.geometry.cameras import CameraBatch
from hairlib.geometry.similarity import umeyama
from hairlib.head.lbs import HeadLayer, batch_rodrigues
from hairlib.head.model import HeadModel
from hairlib.head.transform import (  # noqa: F401 - re-exported: the metric scale's readers
    SCENE_UNITS, TRANSFORM_FILE, points_to_metres, read_transform, scene_to_metres, strands_to_metres,
)
from hairlib.io.landmarks import Landmarks
from hairlib.io.scene_types import Scene

log = logging.getLogger("hairlib.head")
MIN_POINTS_PER_VIEW = 4
#: a metric scene whose fitted head is this far from the model's size (|1/s - 1|) is warned about
METRIC_SCALE_WARN = 0.15


def scene_units_of(scene: Scene) -> str:
    """``"m"`` (metric scene) or ``"sfm"`` (arbitrary SfM units) from ``scene.json`` key ``scene_units``."""
    units = (scene.meta or {}).get("scene_units", "m")
    if units not in SCENE_UNITS:
        where = Path(scene.root) / "scene.json" if scene.root is not None else "scene.json"
        raise ValueError(f"{where}: key 'scene_units' must be one of {list(SCENE_UNITS)}, got {units!r}")
    return str(units)


def metric_factor(scene_units: str, scale: float) -> float:
    """scene_to_metres of a head fit with isotropic scale ``scale`` (model metres -> scene units):
    1 / scale for SfM scenes, exactly 1 for metric ones (module docstring)."""
    if scene_units not in SCENE_UNITS:
        raise ValueError(f"head/fit.py: scene_units must be one of {list(SCENE_UNITS)}, got {scene_units!r}")
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"head/fit.py: the fitted scale must be finite and > 0, got {scale!r}")
    return 1.0 / float(scale) if scene_units == "sfm" else 1.0


@dataclass
class HeadFit:
    """Result of :func:`fit_head` (world frame of the scene, metres).

    Attributes:
        betas: (S,) shape; rotation: (3,) axis-angle about J_0; translation: (3,) metres;
        scale: isotropic; model_to_world: (4, 4); vertices: (V, 3) fitted bust;
        landmarks3d: (68, 3); projected: (Vw, 68, 2) fitted landmarks in every view, pixels;
        view_errors_px: view name -> mean reprojection error over its visible landmarks
        (NaN for dropped views); views_used: names; iterations: per stage; final_loss.
    """

    betas: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    scale: float
    model_to_world: np.ndarray
    vertices: np.ndarray
    landmarks3d: np.ndarray
    projected: np.ndarray
    view_errors_px: dict[str, float]
    views_used: list[str]
    iterations: dict[str, int]
    final_loss: float
    model: HeadModel = field(repr=False)
    landmarks: Landmarks = field(repr=False)
    image_paths: list[Path] = field(default_factory=list, repr=False)
    init: str = "triangulation"
    scene_units: str = "m"

    @property
    def scene_to_metres(self) -> float:
        """Factor from scene units to metres (1 / scale for SfM scenes, 1 for metric ones)."""
        return metric_factor(self.scene_units, self.scale)

    def transform_json(self) -> dict:
        """The contents of ``transform.json`` (the scene's metric factor; module docstring)."""
        f = self.scene_to_metres
        sfm = self.scene_units == "sfm"
        return {"scene_units": self.scene_units, "scene_to_metres": f,
                "fit_scale": float(self.scale), "head_fit_scene_to_metres": 1.0 / float(self.scale),
                "applied": bool(sfm),
                "source": ("head fit: scene_to_metres = 1 / fit_scale (the head model is in metres)" if sfm else
                           "metric scene: scene_to_metres = 1; the fit's scale is reported, not applied"),
                "model_to_world": self.model_to_world.tolist(),
                "model_to_metres": (np.diag([f, f, f, 1.0]) @ self.model_to_world).tolist(),
                "meaning": "X_metres = scene_to_metres * X_scene (same origin and axes as the scene's world frame); "
                           "model_to_world maps model metres to scene units"}

    def to_json(self) -> dict:
        return {"betas": self.betas.tolist(), "rotation_axis_angle": self.rotation.tolist(),
                "translation": self.translation.tolist(), "scale": float(self.scale),
                "scene_units": self.scene_units, "scene_to_metres": self.scene_to_metres,
                "model_to_world": self.model_to_world.tolist(), "model": self.model.name,
                "view_errors_px": {k: (None if not np.isfinite(v) else round(float(v), 4))
                                   for k, v in self.view_errors_px.items()},
                "mean_error_px": float(np.nanmean(list(self.view_errors_px.values()))),
                "views_used": self.views_used, "iterations": self.iterations, "final_loss": float(self.final_loss),
                "init": self.init,
                "units": f"translation and vertices in scene units ({self.scene_units}), errors in pixels",
                "transform": "X_world = scale * (R(rotation) (x - J_0) + J_0) + translation"}


# ---------------------------------------------------------------- geometry helpers
def triangulate(P: np.ndarray, uv: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted DLT triangulation. P (K, 3, 4), uv (K, 68, 2), w (K, 68) -> X (68, 3), ok (68,) bool."""
    X, ok = np.zeros((uv.shape[1], 3)), np.zeros(uv.shape[1], bool)
    for j in range(uv.shape[1]):
        k = np.flatnonzero(w[:, j] > 0)
        if len(k) < 2:
            continue
        A = np.concatenate([uv[k, j, 0:1] * P[k, 2] - P[k, 0], uv[k, j, 1:2] * P[k, 2] - P[k, 1]]) * np.tile(w[k, j], 2)[:, None]
        A /= np.linalg.norm(A, axis=1, keepdims=True) + 1e-12
        h = np.linalg.svd(A)[2][-1]
        if abs(h[3]) < 1e-12:
            continue
        X[j] = h[:3] / h[3]
        ok[j] = bool(np.all((P[k] @ np.append(X[j], 1.0))[:, 2] > 0))
    return X, ok


def _rotvec(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_rotvec()


def pseudo_huber(r: torch.Tensor, delta: float) -> torch.Tensor:
    return delta**2 * (torch.sqrt(1.0 + (r / delta) ** 2) - 1.0)


# ---------------------------------------------------------------- silhouette data
def _silhouette_targets(person: list[np.ndarray], bust: list[np.ndarray], n_pixels: int, seed: int, device, dtype):
    import cv2

    rng = np.random.default_rng(seed)
    dts, pix = [], []
    for p, b in zip(person, bust):
        outside = (np.asarray(p) < 0.5).astype(np.uint8)
        dts.append(cv2.distanceTransform(outside, cv2.DIST_L2, 5).astype(np.float64))
        yy, xx = np.nonzero(np.asarray(b) >= 0.5)
        sel = rng.choice(len(xx), min(n_pixels, len(xx)), replace=False) if len(xx) else np.zeros(0, int)
        pix.append(torch.as_tensor(np.stack([xx[sel], yy[sel]], 1), dtype=dtype, device=device))
    return [torch.as_tensor(d, dtype=dtype, device=device) for d in dts], pix


def _sample_dt(dt: torch.Tensor, uv: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Bilinear D(uv) for (N, 2) pixels inside the image; returns values and the inside mask."""
    H, W = dt.shape
    inside = (uv[:, 0] >= 0) & (uv[:, 0] <= W - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= H - 1)
    grid = torch.stack([uv[:, 0] / (W - 1) * 2 - 1, uv[:, 1] / (H - 1) * 2 - 1], 1)[None, None]
    val = torch.nn.functional.grid_sample(dt[None, None], grid, mode="bilinear", align_corners=True)[0, 0, 0]
    return val, inside


# ---------------------------------------------------------------- the fit
def fit_head(scene: Scene, landmarks: Landmarks, model: HeadModel, *, device="cpu", num_shape: int | None = None,
             silhouette: bool = False, bust_masks: list[np.ndarray] | None = None,
             person_masks: list[np.ndarray] | None = None, noise_px: float = 2.0, shape_reg: float | None = None,
             huber_px: float = 5.0, silhouette_weight: float = 1.0, stage_iters: tuple[int, int] = (60, 100),
             num_sample_vertices: int = 1500, seed: int = 0) -> HeadFit:
    """Fit ``model`` to the landmarks of ``scene`` (module docstring for the objective).

    Args:
        scene: the calibrated scene (OpenCV cameras, metres).
        landmarks: one entry per scene view (names must match); views without a face or with
            fewer than 4 visible points are dropped with a warning.
        model: HeadModel (template or FLAME); ``meta["lmk_valid"]`` (68,) bool masks landmarks.
        device: torch device or spec ("cpu", "cuda", "auto").
        num_shape: shape components fitted (None: all of the model's).
        silhouette: add the soft silhouette term against ``bust_masks`` and ``person_masks``
            ((H, W) masks in [0, 1], one per scene view: the masks rule's output; required then).
        noise_px: assumed landmark noise (sets the default ``shape_reg``).
        shape_reg: lambda of L_shape (None: noise_px^2 / (2 N)).
        huber_px: delta of the pseudo-Huber loss, pixels.
        stage_iters: L-BFGS iterations of stage 1 and stage 2.
    Raises:
        ValueError: view names differ, or fewer than two views with landmarks remain.
    """
    from hairlib.device import resolve_device

    dev = device if isinstance(device, torch.device) else resolve_device(str(device))
    dt = torch.float64
    units = scene_units_of(scene)
    if silhouette:
        if bust_masks is None or person_masks is None:
            raise ValueError("head/fit.py: silhouette=True needs bust_masks and person_masks (one per scene view, "
                             "from the masks rule's results/{subject}/masks/{bust,person}/; fit_head_dir reads them)")
        if len(bust_masks) != scene.num_views or len(person_masks) != scene.num_views:
            raise ValueError(f"head/fit.py: {len(bust_masks)} bust and {len(person_masks)} person masks for "
                             f"{scene.num_views} views of scene {scene.root}")
    if list(landmarks.names) != list(scene.names):
        raise ValueError(f"head/fit.py: landmarks are for views {landmarks.names[:5]}... but the scene "
                         f"{scene.root} has views {scene.names[:5]}... ({landmarks.num_views} vs {scene.num_views})")
    valid = np.asarray(model.meta.get("lmk_valid", np.ones(68, bool)), bool).reshape(68)
    used = []
    for i, name in enumerate(scene.names):
        n_vis = int(((landmarks.confidence[i] > 0) & valid).sum()) if landmarks.has_face[i] else 0
        if n_vis >= MIN_POINTS_PER_VIEW:
            used.append(i)
        else:
            why = "no face" if not landmarks.has_face[i] else f"only {n_vis} visible landmarks"
            warnings.warn(f"head/fit.py: view {name}: {why}; dropped from the head fit", stacklevel=2)
    if len(used) < 2:
        raise ValueError(f"head/fit.py: fewer than two views with landmarks ({len(used)}: "
                         f"{[scene.names[i] for i in used]}) in scene {scene.root}; the head fit needs at least two")
    cams = [scene.cameras[i] for i in used]
    uv_obs = np.nan_to_num(landmarks.points[used])
    w_obs = landmarks.confidence[used] * valid[None]
    S = model.num_shape if num_shape is None else int(num_shape)
    layer = HeadLayer(model, num_shape=S, dtype=dt, device=dev)

    # ---- initialisation from triangulated landmarks
    P = np.stack([c.P for c in cams])
    Xtri, ok = triangulate(P, uv_obs, w_obs)
    rest = model.landmarks(model.v_template)
    J0 = model.J_regressor[0] @ model.v_template
    if ok.sum() >= 6:
        sim = umeyama(rest[ok], Xtri[ok])
        R0, s0, t0 = sim.R, sim.s, sim.t
        init = "triangulation"
    else:
        c = scene.scale_mat[:3, 3]
        R0, s0, t0 = np.eye(3), 1.0, c - np.asarray(model.meta.get("head_center", rest.mean(0)))
        init = "sphere centre"
    # X = s R x + t0  ==  s (R (x - J0) + J0) + t  with  t = t0 + s R J0 - s J0
    t_init = t0 + s0 * (R0 @ J0) - s0 * J0
    rot = torch.tensor(_rotvec(R0), dtype=dt, device=dev, requires_grad=True)
    d_t = torch.zeros(3, dtype=dt, device=dev, requires_grad=True)  # decimetres from t_init
    log_s = torch.tensor(np.log(s0), dtype=dt, device=dev, requires_grad=True)
    betas = torch.zeros(S, dtype=dt, device=dev, requires_grad=True)
    t_init_t = torch.tensor(t_init, dtype=dt, device=dev)

    cam_batch = CameraBatch.from_cameras(cams, device=dev, dtype=dt)
    uv_t = torch.tensor(uv_obs, dtype=dt, device=dev)
    w_t = torch.tensor(w_obs, dtype=dt, device=dev)
    n_obs = float(w_obs.sum())
    lam = noise_px**2 / (2.0 * n_obs) if shape_reg is None else float(shape_reg)
    nj = layer.num_joints

    def project(X: torch.Tensor) -> torch.Tensor:  # (N, 3) world -> (K, N, 2) pixels in the used views
        return cam_batch.project(X)[0]

    def verts(idx: torch.Tensor | None = None) -> torch.Tensor:
        pose = torch.cat([rot, torch.zeros(3 * (nj - 1), dtype=dt, device=dev)])[None]
        return layer(betas[None], pose, (t_init_t + 0.1 * d_t)[None], torch.exp(log_s)[None, None], vertex_idx=idx)

    sil = None
    if silhouette:
        bm, pm = bust_masks, person_masks
        # the views of the landmark term (tried: all views with masks made L-BFGS stall, see report)
        dts, pix = _silhouette_targets([pm[i] for i in used], [bm[i] for i in used], 300, seed, dev, dt)
        rng = np.random.default_rng(seed)
        sample = torch.as_tensor(rng.choice(len(model.v_template), min(num_sample_vertices, len(model.v_template)),
                                            replace=False), device=dev)
        sil = (dts, pix, sample)

    def objective(with_shape: bool) -> torch.Tensor:
        X = layer.landmarks_subset(verts(layer.lmk_vertex_idx))[0]
        r = torch.linalg.norm(project(X) - uv_t, dim=-1)
        loss = (w_t * pseudo_huber(r, huber_px)).sum() / n_obs
        if with_shape:
            loss = loss + lam * (betas**2).sum()
        if sil is not None and with_shape:  # stage 2 only: stage 1 aligns on landmarks
            dts, pix, sample = sil
            uvs = project(verts(sample)[0])
            terms = []
            for k in range(len(dts)):
                val, inside = _sample_dt(dts[k], uvs[k])
                if inside.any():
                    terms.append(pseudo_huber(val[inside], huber_px).mean())
                if len(pix[k]) and inside.any():
                    terms.append(pseudo_huber(torch.cdist(pix[k], uvs[k][inside]).min(1).values, huber_px).mean())
            if terms:
                loss = loss + silhouette_weight * torch.stack(terms).sum() / len(dts)
        return loss

    iters = {}
    for stage, params, with_shape, n_it in (("global", [rot, d_t, log_s], False, stage_iters[0]),
                                            ("shape", [rot, d_t, log_s, betas], True, stage_iters[1])):
        if n_it <= 0 or (stage == "shape" and S == 0):
            iters[stage] = 0
            continue
        opt = torch.optim.LBFGS(params, lr=0.5, max_iter=n_it, line_search_fn="strong_wolfe",
                                tolerance_grad=1e-7, tolerance_change=1e-9, history_size=20)
        count = [0]

        def closure():
            opt.zero_grad()
            loss = objective(with_shape)
            loss.backward()
            count[0] += 1
            return loss

        opt.step(closure)
        iters[stage] = int(opt.state[opt._params[0]].get("n_iter", count[0]))
        log.info("head fit stage %s: %d iterations, %d evaluations", stage, iters[stage], count[0])
    with torch.no_grad():
        final = float(objective(True))
        v = verts()[0]
        X = layer.landmarks(v[None])[0]
    R = batch_rodrigues(rot.detach()[None])[0].cpu().numpy()
    s = float(torch.exp(log_s).detach())
    t = (t_init_t + 0.1 * d_t).detach().cpu().numpy()
    b = betas.detach().cpu().numpy()
    J0b = model.J_regressor[0] @ model.shaped_vertices(b) if S else J0
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = s * R, s * (J0b - R @ J0b) + t
    Xn = X.cpu().numpy()
    proj = np.stack([c.project(Xn)[0] for c in scene.cameras])
    errs = {}
    for i, name in enumerate(scene.names):
        m = (landmarks.confidence[i] > 0) & valid if i in used else np.zeros(68, bool)
        errs[name] = float(np.linalg.norm(proj[i][m] - landmarks.points[i][m], axis=1).mean()) if m.any() else float("nan")
    fit = HeadFit(b, _rotvec(R), t, s, M, v.cpu().numpy(), Xn, proj, errs, [scene.names[i] for i in used], iters,
                  final, model, landmarks, list(scene.image_paths), init, units)
    if units == "m" and abs(1.0 / s - 1.0) > METRIC_SCALE_WARN:
        log.warning("head fit: metric scene %s but the fitted head is %.2f x the model's size; check the scene's "
                    "units (an SfM scene needs scene.json 'scene_units': 'sfm')", scene.root, s)
    log.info("head fit: scale %.5g, scene units %s, scene_to_metres %.6g", s, units, fit.scene_to_metres)
    return fit


# ---------------------------------------------------------------- outputs
def write_head_fit(out_dir: str | Path, fit: HeadFit) -> Path:
    """Write head.obj, scalp.obj (with UV), scalp_uv.npz, fit.json, transform.json and preview.png to
    ``out_dir`` (meshes in scene units; transform.json holds the factor to metres)."""
    from hairlib.io.images import read_image, write_image
    from hairlib.io.meshes import write_mesh
    from hairlib.io.landmarks import landmarks_preview

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_mesh(out / "head.obj", fit.vertices, fit.model.f)
    sv, sf, suv = fit.model.scalp_mesh(fit.vertices)
    write_mesh(out / "scalp.obj", sv, sf, uv=suv)
    used_idx = np.unique(fit.model.f[fit.model.scalp_faces])
    np.savez_compressed(out / "scalp_uv.npz", vertices=sv, faces=sf, uv=suv, vertex_idx=used_idx,
                        scalp_faces=fit.model.scalp_faces)
    (out / "fit.json").write_text(json.dumps(fit.to_json(), indent=2) + "\n")
    (out / TRANSFORM_FILE).write_text(json.dumps(fit.transform_json(), indent=2) + "\n")
    lmk = fit.landmarks
    names = list(lmk.names)
    cand = [names.index(n) for n in fit.views_used]
    best = max(cand, key=lambda i: (lmk.confidence[i] > 0).sum()) if cand else 0
    if fit.image_paths:
        img = read_image(fit.image_paths[best])
        img = landmarks_preview(img, lmk.points[best], lmk.confidence[best], color=(0, 255, 0))
        img = landmarks_preview(img, fit.projected[best], None, color=(255, 0, 255))
        write_image(out / "preview.png", img)
    return out


def fit_head_dir(scene_dir: str | Path, landmarks_dir: str | Path, out_dir: str | Path, *,
                 masks_dir: str | Path | None, model: HeadModel | str | Path | None = None, device: str = "auto",
                 silhouette: bool = False, **kwargs) -> HeadFit:
    """Load the scene, landmarks and model (path, HeadModel or None = template), fit, write outputs.

    Args:
        masks_dir: the masks rule's output (``results/{subject}/masks``), the only mask input:
            with ``silhouette`` its ``bust/NNN.png`` and ``person/NNN.png`` of every view are read
            (a missing one is a ValueError naming the view and file); unused otherwise.
        silhouette: add the silhouette term (:func:`fit_head`).
    """
    from hairlib.head.loading import load_head_model
    from hairlib.head.template import template_head
    from hairlib.io.landmarks import load_landmarks
    from hairlib.io.masks import read_view_masks
    from hairlib.io.scene import load_scene

    scene = load_scene(scene_dir)
    lmk = load_landmarks(landmarks_dir)
    head = template_head() if model is None else model if isinstance(model, HeadModel) else load_head_model(model)
    if silhouette:
        if masks_dir is None:
            raise ValueError("head/fit.py fit_head_dir: silhouette=True needs masks_dir (results/{subject}/masks)")
        shapes = [(c.height, c.width) for c in scene.cameras]
        kwargs["bust_masks"] = read_view_masks(masks_dir, "bust", scene.names, shapes)
        kwargs["person_masks"] = read_view_masks(masks_dir, "person", scene.names, shapes)
    fit = fit_head(scene, lmk, head, device=device, silhouette=silhouette, **kwargs)
    write_head_fit(out_dir, fit)
    return fit
