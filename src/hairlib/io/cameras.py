"""NeuS/IDR camera files (``cameras.npz``) and projection-matrix (de)composition.

Convention (NeuS / IDR, see docs/formats.md):
  * ``world_mat_i``: (4, 4) float64 whose top 3x4 block is P_i = K_i [R_i | t_i] (up to a
    positive or negative scale) mapping homogeneous world points to homogeneous pixels; last
    row (0, 0, 0, 1).
  * ``scale_mat_i``: (4, 4) normalisation, X_world = scale_mat @ X_unit (homogeneous); NeuS
    renders with P_unit = world_mat @ scale_mat. It is the same for every view.

In memory every camera is a :class:`hairlib.io.scene_types.Camera` in the OpenCV convention
(x right, y down, z forward, x_cam = R X + t, pixel centres at integer coordinates).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import scipy.linalg

from hairlib.io.scene_types import Camera

_WORLD_KEY = re.compile(r"^world_mat_(\d+)$")
_SCALE_KEY = re.compile(r"^scale_mat_(\d+)$")


def decompose_projection(
    P: np.ndarray, *, where: str = "decompose_projection"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split a projection matrix into intrinsics and pose, P ~ K [R | t].

    RQ decomposition of the left 3x3 block M = s K R, with the signs fixed so that the focal
    lengths K[0,0], K[1,1] are positive, K[2,2] = 1 and det(R) = +1 (P and -P are the same
    projection; the one with det(R) = +1 puts points with positive depth in front).

    Args:
        P: (3, 4) or (4, 4) projection matrix (the top three rows are used), any units.
        where: label used in error messages (file and key).
    Returns:
        K: (3, 3) float64 upper-triangular intrinsics, pixels, K[2, 2] = 1.
        R: (3, 3) float64 world-to-camera rotation, det +1.
        t: (3,) float64 world-to-camera translation in the world units of P.
    Raises:
        ValueError: wrong shape, non-finite entries, or singular (rank < 3 or det(M) ~ 0).
    """
    P = np.asarray(P, dtype=np.float64)
    if P.shape not in ((3, 4), (4, 4)):
        raise ValueError(f"{where}: projection matrix must be (3, 4) or (4, 4), got shape {P.shape}")
    if not np.all(np.isfinite(P)):
        raise ValueError(f"{where}: projection matrix has non-finite entries")
    P = P[:3]
    M = P[:, :3]
    scale = float(np.linalg.norm(M))
    det = float(np.linalg.det(M))
    if scale == 0.0 or abs(det) <= 1e-12 * scale**3 or np.linalg.matrix_rank(P) < 3:
        rank = np.linalg.matrix_rank(P)
        raise ValueError(f"{where}: projection matrix is singular (det of left 3x3 = {det:.3g}, rank {rank})")
    Kq, Rq = scipy.linalg.rq(M)
    D = np.diag(np.where(np.diag(Kq) < 0, -1.0, 1.0))
    Kq, Rq = Kq @ D, D @ Rq  # D @ D = I, so M = Kq Rq still holds, now with diag(Kq) > 0
    p4 = P[:, 3]
    if np.linalg.det(Rq) < 0:  # P was a negative multiple of K [R | t]: use -P
        Rq, p4 = -Rq, -p4
    t = np.linalg.solve(Kq, p4)
    K = Kq / Kq[2, 2]
    K[np.tril_indices(3, -1)] = 0.0
    return K, Rq, t


def compose_projection(K: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(4, 4) float64 NeuS ``world_mat``: top 3x4 = K [R | t], last row (0, 0, 0, 1).

    Args:
        K: (3, 3) intrinsics, pixels. R: (3, 3) world-to-camera rotation. t: (3,) translation.
    """
    K = np.asarray(K, dtype=np.float64).reshape(3, 3)
    R = np.asarray(R, dtype=np.float64).reshape(3, 3)
    t = np.asarray(t, dtype=np.float64).reshape(3)
    W = np.eye(4)
    W[:3, :4] = K @ np.concatenate([R, t[:, None]], axis=1)
    return W


def normalisation_from_sphere(center: np.ndarray, radius: float) -> np.ndarray:
    """(4, 4) scale_mat mapping the unit sphere onto the sphere (center, radius).

    X_world = scale_mat @ X_unit, i.e. X_world = radius * X_unit + center (metres).
    """
    center = np.asarray(center, dtype=np.float64).reshape(-1)
    if center.shape != (3,) or not np.all(np.isfinite(center)):
        raise ValueError(f"normalisation_from_sphere: center must be 3 finite numbers, got {center}")
    if not np.isfinite(radius) or radius <= 0:
        raise ValueError(f"normalisation_from_sphere: radius must be positive and finite, got {radius}")
    S = np.eye(4)
    S[:3, :3] *= float(radius)
    S[:3, 3] = center
    return S


def check_scale_mat(S: np.ndarray, where: str) -> np.ndarray:
    """Validate a (4, 4) similarity-like normalisation; returns it as float64."""
    S = np.asarray(S, dtype=np.float64)
    if S.shape != (4, 4):
        raise ValueError(f"{where}: scale_mat must be (4, 4), got shape {S.shape}")
    if not np.all(np.isfinite(S)):
        raise ValueError(f"{where}: scale_mat has non-finite entries")
    if not np.allclose(S[3], [0, 0, 0, 1], atol=1e-9):
        raise ValueError(f"{where}: scale_mat last row must be (0, 0, 0, 1), got {S[3].tolist()}")
    if abs(np.linalg.det(S[:3, :3])) <= 1e-15:
        raise ValueError(f"{where}: scale_mat is singular")
    return S


def view_indices(keys: Sequence[str], prefix: str = "world_mat") -> list[int]:
    """Sorted view indices i of the keys ``{prefix}_i`` (NeuS naming)."""
    pat = _WORLD_KEY if prefix == "world_mat" else re.compile(rf"^{re.escape(prefix)}_(\d+)$")
    return sorted(int(m.group(1)) for k in keys if (m := pat.match(k)))


def read_cameras_npz(
    path: str | Path,
    num_views: int | None,
    image_sizes: Sequence[tuple[int, int]] | tuple[int, int] | None,
) -> tuple[list[Camera], np.ndarray]:
    """Read a NeuS/IDR ``cameras.npz`` into OpenCV cameras.

    Args:
        path: the .npz file; world units are those of the file (metres for our scenes).
        num_views: expected number of views (keys world_mat_0 .. world_mat_{N-1}); None: take
            every world_mat_i, which must then be numbered 0..N-1 without gaps.
        image_sizes: (width, height) per view, or one (width, height) for all; None: use the
            ``image_size_i`` keys that :func:`write_cameras_npz` stores (error if absent).
    Returns:
        cameras: N Cameras (K, R, t decomposed from world_mat_i).
        scale_mat: (4, 4) float64 shared normalisation (identity when the file has none).
    Raises:
        ValueError naming the file and key: missing world_mat_i, extra views, bad shape or
        last row, non-finite entries, singular P, scale_mats missing for some views or unequal.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: camera file not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: np.asarray(z[k]) for k in z.files}
    except Exception as e:  # noqa: BLE001 - any decode failure is a bad file
        raise ValueError(f"{path}: not a readable .npz file ({e})") from e
    found = view_indices(list(data))
    if num_views is None:
        num_views = len(found)
        if num_views == 0:
            raise ValueError(f"{path}: no world_mat_i keys")
    if num_views < 1:
        raise ValueError(f"{path}: num_views must be >= 1, got {num_views}")
    missing = [i for i in range(num_views) if i not in found]
    if missing:
        raise ValueError(f"{path}: missing key world_mat_{missing[0]} "
                         f"({len(missing)} of {num_views} views have no camera)")
    extra = [i for i in found if i >= num_views]
    if extra:
        raise ValueError(f"{path}: extra views: key world_mat_{extra[0]} but only {num_views} views expected")
    sizes = _sizes(path, data, num_views, image_sizes)

    cameras = []
    for i in range(num_views):
        key = f"world_mat_{i}"
        W = data[key].astype(np.float64)
        if W.shape not in ((3, 4), (4, 4)):
            raise ValueError(f"{path}: key {key} must be (4, 4) or (3, 4), got shape {W.shape}")
        if not np.all(np.isfinite(W)):
            raise ValueError(f"{path}: key {key} has non-finite entries")
        if W.shape == (4, 4) and not np.allclose(W[3], [0, 0, 0, 1], atol=1e-9):
            raise ValueError(f"{path}: key {key} last row must be (0, 0, 0, 1), got {W[3].tolist()}")
        K, R, t = decompose_projection(W, where=f"{path}: key {key}")
        cameras.append(Camera(K=K, R=R, t=t, width=sizes[i][0], height=sizes[i][1]))

    scale_keys = view_indices(list(data), "scale_mat")
    if not scale_keys:
        return cameras, np.eye(4)
    for i in scale_keys:
        if i >= num_views:
            raise ValueError(f"{path}: extra views: key scale_mat_{i} but only {num_views} views expected")
    S0 = None
    for i in range(num_views):
        key = f"scale_mat_{i}"
        if key not in data:
            raise ValueError(f"{path}: missing key {key} (scale_mat must be given for every view or none)")
        S = check_scale_mat(data[key], f"{path}: key {key}")
        if S0 is None:
            S0 = S
        elif not np.allclose(S, S0, rtol=1e-6, atol=1e-9 * max(1.0, float(np.abs(S0).max()))):
            raise ValueError(f"{path}: inconsistent scale_mats: key {key} differs from scale_mat_0")
    return cameras, S0


def _sizes(path: Path, data: dict, n: int, image_sizes) -> list[tuple[int, int]]:
    if image_sizes is None:
        out = []
        for i in range(n):
            key = f"image_size_{i}"
            if key not in data:
                raise ValueError(f"{path}: missing key {key} and no image sizes given")
            out.append(tuple(int(v) for v in np.asarray(data[key]).reshape(-1)[:2]))
    else:
        arr = np.asarray(image_sizes, dtype=np.int64)
        if arr.shape == (2,):
            arr = np.repeat(arr[None], n, 0)
        if arr.shape != (n, 2):
            raise ValueError(f"{path}: image_sizes must be (width, height) or {n} of them, got shape {arr.shape}")
        out = [(int(w), int(h)) for w, h in arr]
    for i, (w, h) in enumerate(out):
        if w < 1 or h < 1:
            raise ValueError(f"{path}: view {i} has invalid image size {w}x{h}")
    return out


def write_cameras_npz(path: str | Path, cameras: Sequence[Camera], scale_mat: np.ndarray | None = None) -> None:
    """Write cameras as a NeuS/IDR ``cameras.npz``.

    Keys per view i: ``world_mat_i`` (4, 4) = compose_projection(K, R, t), ``scale_mat_i``
    (4, 4) (the same ``scale_mat`` for all views, identity when None), and for convenience
    ``camera_mat_i`` (3, 3) K, ``R_i`` (3, 3), ``t_i`` (3,), ``image_size_i`` (2,) int
    (width, height). Readers treat world_mat_i and scale_mat_i as authoritative.
    """
    path = Path(path)
    if len(cameras) == 0:
        raise ValueError(f"{path}: no cameras to write")
    S = check_scale_mat(np.eye(4) if scale_mat is None else scale_mat, f"{path}: scale_mat")
    out: dict[str, np.ndarray] = {}
    for i, cam in enumerate(cameras):
        W = compose_projection(cam.K, cam.R, cam.t)
        if not np.all(np.isfinite(W)):
            raise ValueError(f"{path}: camera {i} has non-finite entries")
        out[f"world_mat_{i}"] = W
        out[f"scale_mat_{i}"] = S
        out[f"camera_mat_{i}"] = np.asarray(cam.K, dtype=np.float64)
        out[f"R_{i}"] = np.asarray(cam.R, dtype=np.float64)
        out[f"t_{i}"] = np.asarray(cam.t, dtype=np.float64).reshape(3)
        out[f"image_size_{i}"] = np.array([cam.width, cam.height], dtype=np.int64)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        np.savez(f, **out)


def check_camera(cam: Camera, where: str) -> None:
    """Validate one in-memory Camera (finite, K upper-triangular with positive focals,
    R orthonormal with det +1, positive image size)."""
    K, R, t = (np.asarray(a, dtype=np.float64) for a in (cam.K, cam.R, cam.t))
    if K.shape != (3, 3) or R.shape != (3, 3) or t.reshape(-1).shape != (3,):
        raise ValueError(f"{where}: camera K, R, t must be (3, 3), (3, 3), (3,), got {K.shape}, {R.shape}, {t.shape}")
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
        raise ValueError(f"{where}: camera has non-finite entries")
    if K[0, 0] <= 0 or K[1, 1] <= 0 or abs(K[2, 2] - 1) > 1e-9 or np.any(np.abs(K[[1, 2, 2], [0, 0, 1]]) > 1e-9):
        raise ValueError(f"{where}: K must be upper-triangular with positive focal lengths and K[2,2] = 1, "
                         f"got {K.tolist()}")
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError(f"{where}: R is not a rotation (orthonormal, det +1)")
    if int(cam.width) < 1 or int(cam.height) < 1:
        raise ValueError(f"{where}: invalid image size {cam.width}x{cam.height}")
