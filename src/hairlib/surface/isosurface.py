"""Zero level sets of Stage I's SDF grids as triangle meshes (marching cubes, Lewiner et al. 2003).

Faces are wound counter-clockwise seen from outside (f > 0), so face normals point out of the
hair / bust volume, the convention the visibility test and the Stage II normals rely on.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from hairlib.coarse.grids import SDFGrid, load_grid


def grid_arrays(grid: SDFGrid | str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sdf (Nx, Ny, Nz) float32, bbox_min (3,), bbox_max (3,)) of a grid or grid file (world, metres)."""
    g = load_grid(grid) if isinstance(grid, (str, Path)) else grid
    return (g.sdf.detach().cpu().numpy().astype(np.float32), g.bbox_min.detach().cpu().numpy().astype(np.float64),
            g.bbox_max.detach().cpu().numpy().astype(np.float64))


def voxel_size(grid: SDFGrid | str | Path) -> float:
    """Largest sample spacing of a grid, metres."""
    sdf, lo, hi = grid_arrays(grid)
    return float(((hi - lo) / (np.array(sdf.shape) - 1)).max())


def sdf_mesh(grid: SDFGrid | str | Path, level: float = 0.0, name: str = "grid") -> trimesh.Trimesh:
    """The ``level`` set of an SDF grid (negative inside) as a mesh in the world frame, metres.

    Args:
        grid: an :class:`SDFGrid` or a grid file (``hairlib.coarse.grids`` format).
        level: iso-value, metres.
        name: what the grid is, for error messages ("hair", "bust").
    Returns:
        trimesh.Trimesh (process=False: vertex order as marching cubes gives it), faces wound so
        that normals point towards increasing f (outwards).
    Raises:
        ValueError: the grid has no crossing of ``level`` (empty or full volume).
    """
    from skimage.measure import marching_cubes

    sdf, lo, hi = grid_arrays(grid)
    where = grid if isinstance(grid, (str, Path)) else f"the {name} grid"
    if not np.all(np.isfinite(sdf)):
        raise ValueError(f"{where}: the {name} SDF has non-finite values")
    if not (float(sdf.min()) < level < float(sdf.max())):
        raise ValueError(f"{where}: the {name} SDF never crosses level {level} (range {sdf.min():.4g} .. "
                         f"{sdf.max():.4g} m): nothing to mesh")
    spacing = (hi - lo) / (np.array(sdf.shape) - 1)
    # skimage's default winding ('descent') gives right-hand face normals pointing towards increasing
    # values, i.e. out of the volume for an SDF that is negative inside (checked in tests/test_surface.py)
    v, f, _, _ = marching_cubes(sdf, level=level, spacing=tuple(spacing), gradient_direction="descent")
    mesh = trimesh.Trimesh(v + lo, f.astype(np.int64), process=False)
    # drop zero-area faces (marching cubes emits some on flat crossings); they carry no visibility
    area = mesh.area_faces
    if (area <= 0).any():
        mesh.update_faces(area > 0)
        mesh.remove_unreferenced_vertices()
    return mesh


def join_meshes(hair: trimesh.Trimesh, bust: trimesh.Trimesh) -> tuple[trimesh.Trimesh, int]:
    """Hair and bust as one mesh (hair vertices and faces first) for occlusion tests.

    Returns:
        the joined mesh and the number of hair faces F_h: faces [0, F_h) are hair, the rest bust.
    """
    nv = len(hair.vertices)
    v = np.concatenate([np.asarray(hair.vertices), np.asarray(bust.vertices)])
    f = np.concatenate([np.asarray(hair.faces), np.asarray(bust.faces) + nv])
    return trimesh.Trimesh(v, f, process=False), len(hair.faces)
