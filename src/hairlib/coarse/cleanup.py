"""Clean-up of Stage I's exported SDF grids: the reconstruction domain and connected components.

Training only ever queries the fields inside the unit sphere and, with carving, inside the visual hull
of the person masks (:func:`hairlib.coarse.trainer.ray_bounds`). Outside that domain the grids keep
whatever initialisation and smoothing left there, and marching cubes on the full cube turns it into
surfaces no view constrains. Inside the domain, the hair volume occludes the bust from every view, so
bust "floaters" there are invisible to the colour and mask losses too. Both are removed here, on the
exported grid (the renderer already treats everything outside the domain as empty):

* :func:`restrict_to_domain`: f = max(f, margin) at grid points outside the sphere or the hull (f_hair
  always; f_bust takes its prior there instead, the fitted head mesh's SDF, when it started from it:
  ``CoarseConfig.bust_init = "head"``, :func:`hairlib.coarse.export.clean_grids`);
* :func:`keep_components`: of the connected components of {f < 0} (26-connectivity) keep those whose
  voxel count is at least ``min_fraction`` of the largest one (1.0: the largest only); the others get
  f = max(|f|, margin), i.e. they become empty space at about their former depth.

Measured in benchmarks/reports/coarse_study/README.md.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def restrict_to_domain(sdf: np.ndarray, inside: np.ndarray, margin: float) -> tuple[np.ndarray, int]:
    """f outside the domain raised to at least ``margin``.

    Args:
        sdf: (N, N, N) signed distances (any unit; negative inside).
        inside: (N, N, N) bool, the grid points inside the reconstruction domain.
        margin: > 0, the value (same unit as ``sdf``) given to removed interior points.
    Returns:
        the new grid (a copy) and how many interior points (f < 0) were outside the domain.
    """
    if inside.shape != sdf.shape:
        raise ValueError(f"restrict_to_domain: inside {inside.shape} must match sdf {sdf.shape}")
    out = np.array(sdf, dtype=np.float32, copy=True)
    drop = ~inside & (out < margin)
    removed = int((~inside & (out < 0)).sum())
    out[drop] = margin
    return out, removed


def keep_components(sdf: np.ndarray, min_fraction: float, margin: float) -> tuple[np.ndarray, dict]:
    """Drop the small connected components of the interior {f < 0}.

    Args:
        sdf: (N, N, N) signed distances (negative inside).
        min_fraction: keep components of at least this fraction of the largest one's voxel count;
            1.0 keeps only the largest, 0 keeps all (the grid comes back unchanged).
        margin: > 0, the least value given to the voxels of a dropped component.
    Returns:
        the new grid (a copy) and ``{"components", "kept", "removed_voxels", "interior_voxels"}``.
    """
    if not 0 <= min_fraction <= 1:
        raise ValueError(f"keep_components: min_fraction must be in [0, 1], got {min_fraction}")
    out = np.array(sdf, dtype=np.float32, copy=True)
    interior = out < 0
    labels, n = ndimage.label(interior, structure=np.ones((3, 3, 3), bool))
    info = {"components": int(n), "kept": int(n), "removed_voxels": 0, "interior_voxels": int(interior.sum())}
    if n <= 1 or min_fraction <= 0:
        return out, info
    sizes = np.bincount(labels.ravel(), minlength=n + 1)[1:]
    keep = np.zeros(n + 1, bool)
    keep[1:] = sizes >= min_fraction * sizes.max()
    drop = interior & ~keep[labels]
    out[drop] = np.maximum(np.abs(out[drop]), margin)
    info.update(kept=int(keep.sum()), removed_voxels=int(drop.sum()))
    return out, info
