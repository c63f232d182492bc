"""The scalp region under the hair: the head fit's scalp cut where f_hair is small.

As the official cut_scalp.py: the scalp vertices x of the fitted head with f_hair(x) < d are
kept (inside the hair volume or within d of it), and the faces whose three vertices are kept;
d = 0.07 in its NeuS unit sphere, i.e. 0.07 x the bounding-sphere radius in scene units. The
scalp UV of the template is carried over, so Stage II can place roots in the same texture.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from hairlib.coarse.grids import SDFGrid


@dataclass
class ScalpCut:
    """The cut scalp: vertices (Vc, 3) world; faces (Fc, 3) into them; uv (Vc, 2) in [0, 1]^2;
    vertex_idx (Vc,) indices into the head fit's scalp vertices (``head/scalp_uv.npz``);
    distance: the threshold d used, scene units."""

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    vertex_idx: np.ndarray
    distance: float


def read_head_scalp(head_dir: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices (Vs, 3), faces (Fs, 3), uv (Vs, 2)) of ``head_dir/scalp_uv.npz`` (head fit output)."""
    p = Path(head_dir) / "scalp_uv.npz"
    if not p.is_file():
        raise ValueError(f"{p}: not found (the head rule writes it)")
    with np.load(p) as z:
        missing = {"vertices", "faces", "uv"} - set(z.files)
        if missing:
            raise ValueError(f"{p}: missing key(s) {sorted(missing)}")
        return np.asarray(z["vertices"], np.float64), np.asarray(z["faces"], np.int64), np.asarray(z["uv"], np.float64)


def cut_scalp(vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray, hair: SDFGrid, distance: float) -> ScalpCut:
    """Keep the scalp vertices with f_hair < ``distance`` and the faces all of whose vertices are kept.

    Args:
        vertices: (Vs, 3) scalp vertices, world. faces: (Fs, 3). uv: (Vs, 2).
        hair: the hair SDF grid (same frame).
        distance: d, scene units.
    Raises:
        ValueError: no scalp face is left (the hair SDF lies nowhere near the head's scalp:
            check that coarse and head are of the same subject and frame).
    """
    with torch.no_grad():
        f = hair.query(torch.as_tensor(vertices, dtype=torch.float32, device=hair.device)).cpu().numpy()
    keep = f < distance
    fk = faces[keep[faces].all(1)]
    if len(fk) == 0:
        raise ValueError(f"surface/scalp.py: no scalp face within {distance:.4g} of the hair surface (f_hair at "
                         f"the scalp ranges {f.min():.4g} .. {f.max():.4g}); are coarse/ and head/ of one subject?")
    used = np.unique(fk)
    remap = np.full(len(vertices), -1, np.int64)
    remap[used] = np.arange(len(used))
    return ScalpCut(vertices[used], remap[fk], uv[used], used, float(distance))
