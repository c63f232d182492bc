"""Head-fit backend ``mesh``: the FLAME-layout model fitted to a given triangle mesh or point cloud.

For subjects without a detectable face (the back of a head, a mannequin) or with a known head
mesh. Like the landmark fit (:mod:`hairlib.head.fit`) it has two stages, global similarity then
shape, but its data term is geometric:

    L = (1 / |Y|) sum_y rho(min_x |x - y|) + (1 / |X|) sum_x rho(min_y |x - y|)          (Chamfer)
      + w_n (1 / |X|) sum_x (1 - |n_x . n_y(x)|)                                          (normals)
      + lambda ||beta||^2                                                                   (shape)

X: model vertices (a fixed random subset) posed as X_world = s (R (x - J_0) + J_0) + t (the landmark
fit's transform, FLAME's global rotation about the root joint); Y: samples of the target; rho the
pseudo-Huber loss with ``huber`` metres of the target's frame (robust to parts the other lacks, a
cropped neck, shoulders); normals compared without sign (a point cloud's normals are unoriented).

The target's frame is unknown (up axis, facing, e.g. +Z up with the face towards -Y, units):
both point sets are centred and scaled to unit RMS radius, and the model is aligned from many
starting rotations: the 24 rotations mapping the model's principal axes onto the target's (every
axis permutation and sign with det +1), and the 24 axis-aligned rotations of the cube. Each start
is refined by trimmed similarity ICP (Umeyama on mutual nearest neighbours); the start with the
smallest symmetric Chamfer wins. Stage 2 then runs L-BFGS on rotation, translation, scale and
betas, with nearest neighbours recomputed between rounds (ICP-style).

The fitted head gives the same head folder as the landmark fit (:func:`hairlib.head.fit.write_head_fit`):
head.obj, scalp.obj and scalp_uv.npz (the template's scalp and UV carried over), fit.json,
transform.json.
"""

from __future__ import annotations

import itertools
import json
import logging
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import trimesh
from scipy.spatial import cKDTree

from hairlib.geometry.similarity import umeyama
from hairlib.head.lbs import HeadLayer, batch_rodrigues
from hairlib.head.config import MeshFitSettings  # noqa: F401 - re-exported: the mesh fit's sizes (HeadConfig.mesh_fit)
from hairlib.head.model import HeadModel

log = logging.getLogger("hairlib.head")


@dataclass
class MeshFit:
    """Result of :func:`fit_head_to_mesh` (target frame and units).

    Attributes: betas (S,), rotation (3,) axis-angle about J_0, translation (3,), scale (model metres
    -> target units), model_to_world (4, 4), vertices (V, 3), chamfer (symmetric mean distance
    between the fitted model and the target samples, target units), start (the index and kind of the
    winning starting rotation), start_chamfers (the ICP score of each start).
    """

    betas: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    scale: float
    model_to_world: np.ndarray
    vertices: np.ndarray
    chamfer: float
    start: str
    start_chamfers: list[float]


# ---------------------------------------------------------------- inputs
def target_points(target: trimesh.Trimesh | np.ndarray, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) samples of a mesh (area-uniform, face normals) or of an (N, 3) point cloud (a subset;
    normals from the 12 nearest neighbours' PCA, unoriented)."""
    if isinstance(target, trimesh.Trimesh):
        if len(target.faces) == 0:
            raise ValueError("head/fit_mesh.py: the target mesh has no faces")
        p, f = trimesh.sample.sample_surface(target, n, seed=seed)
        return np.asarray(p, np.float64), np.asarray(target.face_normals, np.float64)[f]
    P = np.asarray(target, np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < 20 or not np.all(np.isfinite(P)):
        raise ValueError(f"head/fit_mesh.py: a target point cloud must be finite (N, 3) with N >= 20, got {P.shape}")
    if len(P) > n:
        P = P[np.random.default_rng(seed).choice(len(P), n, replace=False)]
    _, idx = cKDTree(P).query(P, k=12)
    nb = P[idx] - P[idx].mean(1, keepdims=True)
    _, _, Vt = np.linalg.svd(nb, full_matrices=False)
    return P, Vt[:, -1]


def _pca(P: np.ndarray) -> np.ndarray:
    """(3, 3) principal axes as columns (largest first), det +1."""
    _, _, Vt = np.linalg.svd(P - P.mean(0), full_matrices=False)
    V = Vt.T
    if np.linalg.det(V) < 0:
        V[:, 2] *= -1
    return V


def candidate_rotations(model_pts: np.ndarray, target_pts: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """Starting rotations (model frame -> target frame): principal-axis matches and cube rotations."""
    perms = []
    for p in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            M = np.zeros((3, 3))
            M[np.arange(3), p] = signs
            if np.linalg.det(M) > 0:
                perms.append(M)
    Vm, Vt = _pca(model_pts), _pca(target_pts)
    out = [(f"pca{i}", Vt @ M @ Vm.T) for i, M in enumerate(perms)]
    out += [(f"cube{i}", M) for i, M in enumerate(perms)]
    return out


# ---------------------------------------------------------------- stage 1: global similarity
def _chamfer(X: np.ndarray, Y: np.ndarray, ty: cKDTree) -> float:
    dx, _ = ty.query(X)
    dy, _ = cKDTree(X).query(Y)
    return 0.5 * (float(dx.mean()) + float(dy.mean()))


def similarity_icp(X: np.ndarray, Y: np.ndarray, ty: cKDTree, s: float, R: np.ndarray, t: np.ndarray,
                   iters: int, trim: float) -> tuple[float, np.ndarray, np.ndarray, float]:
    """Trimmed similarity ICP of X (model) onto Y from (s, R, t); returns s, R, t and the final Chamfer."""
    for _ in range(iters):
        Xw = s * X @ R.T + t
        dx, ix = ty.query(Xw)
        dy, iy = cKDTree(Xw).query(Y)
        src = np.concatenate([X, X[iy]])
        dst = np.concatenate([Y[ix], Y])
        d = np.concatenate([dx, dy])
        keep = d <= trim * np.median(d) + 1e-12
        sim = umeyama(src[keep], dst[keep])
        s, R, t = float(sim.s), np.asarray(sim.R), np.asarray(sim.t)
    return s, R, t, _chamfer(s * X @ R.T + t, Y, ty)


# ---------------------------------------------------------------- stage 2: shape
def fit_head_to_mesh(target: trimesh.Trimesh | np.ndarray, model: HeadModel, *, num_shape: int | None = None,
                     settings: MeshFitSettings | None = None, device: str | torch.device = "cpu") -> MeshFit:
    """Fit ``model`` to a target mesh or (N, 3) point cloud in any frame (module docstring).

    Args:
        target: trimesh.Trimesh or (N, 3) points, in the scene's frame and units.
        model: the head model (template or FLAME layout); its scalp region and UV are carried over.
        num_shape: shape components fitted (None: all of the model's; 0: similarity only).
        settings: sizes and weights.
        device: torch device of stage 2.
    """
    from scipy.spatial.transform import Rotation

    st = settings or MeshFitSettings()
    rng = np.random.default_rng(st.seed)
    Y, Ny = target_points(target, st.target_samples, st.seed)
    ty = cKDTree(Y)
    vt = model.v_template
    sub = np.sort(rng.choice(len(vt), min(st.model_samples, len(vt)), replace=False))
    X = vt[sub]
    # normalise both: centroid and RMS radius, so every start begins at the right place and size
    cx, cy = X.mean(0), Y.mean(0)
    rx, ry = np.sqrt(((X - cx) ** 2).sum(1).mean()), np.sqrt(((Y - cy) ** 2).sum(1).mean())
    s0 = ry / rx
    # coarse search over every start on a few points, then the best few refined on all of them
    cs = rng.choice(len(X), min(st.search_samples, len(X)), replace=False)
    Yc = Y[rng.choice(len(Y), min(st.search_samples, len(Y)), replace=False)]
    tyc = cKDTree(Yc)
    scores, starts = [], []
    for name, R0 in candidate_rotations(X, Y):
        t0 = cy - s0 * R0 @ cx
        s, R, t, c = similarity_icp(X[cs], Yc, tyc, s0, R0, t0, st.search_iters, st.trim)
        scores.append(c)
        starts.append((name, s, R, t))
    best = None
    for k in np.argsort(scores)[:st.refine_starts]:
        name, s, R, t = starts[k]
        s, R, t, c = similarity_icp(X, Y, ty, s, R, t, st.icp_iters, st.trim)
        if best is None or c < best[0]:
            best = (c, name, s, R, t)
    assert best is not None
    c1, start, s1, R1, t1 = best
    log.info("mesh fit: best of %d starts is %s (Chamfer %.4g, scale %.4g)", len(scores), start, c1, s1)

    dev = device if isinstance(device, torch.device) else torch.device(device)
    dt = torch.float64
    S = model.num_shape if num_shape is None else int(num_shape)
    layer = HeadLayer(model, num_shape=S, dtype=dt, device=dev)
    J0 = model.J_regressor[0] @ vt
    # X = s R x + t1  ==  s (R (x - J0) + J0) + t  with  t = t1 + s R J0 - s J0
    t_init = t1 + s1 * (R1 @ J0) - s1 * J0
    rot = torch.tensor(Rotation.from_matrix(R1).as_rotvec(), dtype=dt, device=dev, requires_grad=True)
    d_t = torch.zeros(3, dtype=dt, device=dev, requires_grad=True)
    log_s = torch.tensor(np.log(s1), dtype=dt, device=dev, requires_grad=True)
    betas = torch.zeros(max(S, 1), dtype=dt, device=dev, requires_grad=S > 0)
    t0_t = torch.tensor(t_init, dtype=dt, device=dev)
    Yt, Nyt = torch.tensor(Y, dtype=dt, device=dev), torch.tensor(Ny, dtype=dt, device=dev)
    sub_t = torch.as_tensor(sub, device=dev)
    nj = layer.num_joints

    # model normals: the rest-pose normals turned by R (the shape's effect on normals is neglected)
    n_rest = torch.tensor(np.asarray(trimesh.Trimesh(vt, model.f, process=False).vertex_normals)[sub], dtype=dt,
                          device=dev)

    def verts(idx: torch.Tensor | None = sub_t) -> torch.Tensor:
        pose = torch.cat([rot, torch.zeros(3 * (nj - 1), dtype=dt, device=dev)])[None]
        return layer(betas[None, :S], pose, (t0_t + 0.1 * s1 * d_t)[None], torch.exp(log_s)[None, None], vertex_idx=idx)[0]

    def rho(d2: torch.Tensor, delta: float) -> torch.Tensor:  # pseudo-Huber of d, in units of delta^2
        return torch.sqrt(1.0 + d2 / delta**2) - 1.0

    for rnd in range(st.rounds):
        with torch.no_grad():
            Xw = verts().cpu().numpy()
        _, ix = ty.query(Xw)  # nearest target sample of each model vertex
        _, iy = cKDTree(Xw).query(Y)  # nearest model vertex of each target sample
        ix_t, iy_t = torch.as_tensor(ix, device=dev), torch.as_tensor(iy, device=dev)
        params = [rot, d_t, log_s] + ([betas] if S > 0 and rnd > 0 else [])  # round 0: similarity only
        opt = torch.optim.LBFGS(params, lr=0.5, max_iter=st.lbfgs_iters, line_search_fn="strong_wolfe",
                                tolerance_grad=1e-9, tolerance_change=1e-11, history_size=20)

        def closure():
            opt.zero_grad()
            Xs = verts()
            n = n_rest @ batch_rodrigues(rot[None])[0].T
            # residuals in model metres (target units / s1): huber and weights do not depend on the target's units
            ex, ey = (Xs - Yt[ix_t]) / s1, (Yt - Xs[iy_t]) / s1
            # point-to-plane (insensitive to how sparsely either side is sampled) plus a little point-to-point
            px, py = (ex * Nyt[ix_t]).sum(-1), (ey * n[iy_t]).sum(-1)
            loss = rho(px**2, st.huber).mean() + rho(py**2, st.huber).mean()
            loss = loss + st.point_weight * (rho((ex**2).sum(-1), st.huber).mean() + rho((ey**2).sum(-1), st.huber).mean())
            loss = loss + st.normal_weight * (1.0 - (n * Nyt[ix_t]).sum(-1).abs()).mean()
            if S > 0:
                loss = loss + st.shape_reg * (betas[:S] ** 2).sum()
            loss.backward()
            return loss

        opt.step(closure)
    with torch.no_grad():
        v = verts(None).cpu().numpy()
    R = batch_rodrigues(rot.detach()[None])[0].cpu().numpy()
    s = float(torch.exp(log_s).detach())
    t = (t0_t + 0.1 * s1 * d_t).detach().cpu().numpy()
    b = betas.detach().cpu().numpy()[:S]
    J0b = model.J_regressor[0] @ model.shaped_vertices(b) if S else J0
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = s * R, s * (J0b - R @ J0b) + t
    return MeshFit(b, Rotation.from_matrix(R).as_rotvec(), t, s, M, v, _chamfer(v[sub], Y, ty), start, scores)


# ---------------------------------------------------------------- files
def read_target(path: str | Path) -> trimesh.Trimesh | np.ndarray:
    """A target mesh (.obj / .ply / .stl / .off with faces) or point cloud (.ply without faces, .xyz,
    .npy (N, 3), .npz key ``points``), in the scene's frame. Raises ValueError naming the file."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"config key 'head.mesh': {p} does not exist")
    if p.suffix in (".npy", ".npz"):
        data = np.load(p)
        pts = data["points"] if p.suffix == ".npz" else data
        return np.asarray(pts, np.float64)
    try:
        obj = trimesh.load(p, process=False, force=None)
    except Exception as e:  # noqa: BLE001 - trimesh raises many types
        raise ValueError(f"config key 'head.mesh': {p} is not a readable mesh or point cloud ({e})") from e
    if isinstance(obj, trimesh.Scene):
        obj = obj.dump(concatenate=True)
    if isinstance(obj, trimesh.Trimesh) and len(obj.faces):
        return obj
    pts = np.asarray(getattr(obj, "vertices", np.zeros((0, 3))), np.float64)
    if len(pts) < 20:
        raise ValueError(f"config key 'head.mesh': {p} holds neither faces nor at least 20 points")
    return pts


def mesh_fit_to_head_fit(fit: MeshFit, model: HeadModel, scene_units: str = "m"):
    """The :class:`hairlib.head.fit.HeadFit` of a mesh fit (no landmarks, no views), for write_head_fit."""
    from hairlib.head import fit as lfit

    no_views = lfit.Landmarks(points=np.zeros((0, 68, 2)), confidence=np.zeros((0, 68)), has_face=np.zeros(0, bool),
                              names=[], backend="none (mesh fit)")
    lmk3d = model.landmarks(fit.vertices)
    return lfit.HeadFit(fit.betas, fit.rotation, fit.translation, fit.scale, fit.model_to_world, fit.vertices,
                        lmk3d, np.zeros((0, 68, 2)), {}, [], {"mesh": 1}, float(fit.chamfer), model, no_views, [],
                        init=f"mesh fit, start {fit.start}", scene_units=scene_units)


def fit_mesh_dir(scene_dir: str | Path | None, mesh_path: str | Path, out_dir: str | Path, *,
                 model: HeadModel | None = None, device: str = "cpu", settings: MeshFitSettings | None = None) -> MeshFit:
    """Fit the head model to the mesh / point cloud at ``mesh_path`` (scene frame) and write the head
    folder (head.obj, scalp.obj, scalp_uv.npz, fit.json, transform.json) through write_head_fit.

    Args:
        scene_dir: the scene, for its units (``scene.json`` ``scene_units``; None: metric).
        model: the head model (None: the template).
    """
    from hairlib.head import fit as lfit
    from hairlib.head.template import template_head

    units = "m"
    if scene_dir is not None:
        from hairlib.io.scene import load_scene

        units = lfit.scene_units_of(load_scene(scene_dir))
    head = model if model is not None else template_head()
    fit = fit_head_to_mesh(read_target(mesh_path), head, settings=settings, device=device)
    hf = mesh_fit_to_head_fit(fit, head, units)
    out = Path(out_dir)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the mean reprojection error of no view
        lfit.write_head_fit(out, hf)
    info = {"backend": "mesh", "mesh": str(mesh_path), "betas": fit.betas.tolist(),
            "rotation_axis_angle": fit.rotation.tolist(), "translation": fit.translation.tolist(),
            "scale": fit.scale, "scene_units": units, "scene_to_metres": hf.scene_to_metres,
            "model_to_world": fit.model_to_world.tolist(), "model": head.name,
            "chamfer_scene_units": fit.chamfer, "start": fit.start, "start_chamfers": fit.start_chamfers,
            "transform": "X_world = scale * (R(rotation) (x - J_0) + J_0) + translation",
            "settings": {k: getattr(settings or MeshFitSettings(), k) for k in MeshFitSettings.__dataclass_fields__}}
    (out / "fit.json").write_text(json.dumps(info, indent=2) + "\n")
    log.info("mesh head fit written to %s: scale %.5g, start %s, Chamfer %.4g", out, fit.scale, fit.start, fit.chamfer)
    return fit
