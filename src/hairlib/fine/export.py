"""Final strands of Stage II: one strand per scalp texel of Z_geom (up to ``export_strands``), in metres,
trimmed where they enter the bust, written as ``.hair``, ``.ply`` and ``.usdc``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from hairlib.coarse.grids import SDFGrid
from hairlib.head.model import HeadModel
from hairlib.io.strandset import StrandSet
from hairlib.prior.alignment import scalp_frames
from hairlib.prior.textures import scalp_grid_full

from .decode import ScalpRoots, StrandDecoder
from .texture import sample_texture


def texel_roots(head: HeadModel, vertices: np.ndarray, resolution: int) -> ScalpRoots:
    """Roots at the centres of the on-scalp texels of an R x R texture (row-major order)."""
    g = scalp_grid_full(head, vertices, resolution)
    frames = scalp_frames(head, vertices)
    face = g.face_idx[g.mask]
    rows = frames.rows(face)
    return ScalpRoots(torch.as_tensor(g.points[g.mask], dtype=torch.float32),
                      torch.as_tensor(g.uv[g.mask], dtype=torch.float32),
                      torch.as_tensor(frames.rotations[rows], dtype=torch.float32),
                      torch.as_tensor(rows, dtype=torch.int64), len(frames.face_ids))


@torch.no_grad()
def decode_texture_strands(Z_geom: torch.Tensor, decoder: StrandDecoder, roots: ScalpRoots, max_strands: int,
                           seed: int = 0) -> torch.Tensor:
    """(N, L, 3) world strands (metres) at up to ``max_strands`` of ``roots`` (a seeded subset if more)."""
    n = len(roots.points)
    if n > max_strands:
        idx = np.sort(np.random.default_rng(seed).choice(n, max_strands, replace=False))
        roots = roots.subset(torch.as_tensor(idx))
    roots = roots.to(Z_geom.device)
    z = sample_texture(Z_geom, roots.uv)
    return decoder.decode_codes(z, roots)


def trim_inside_bust(strands: np.ndarray, f_bust: SDFGrid | None, depth: float) -> StrandSet:
    """Cut every (N, L, 3) strand before its first point deeper than ``depth`` metres inside f_bust;
    strands left with fewer than 2 points are dropped. None keeps every strand whole."""
    arr = np.asarray(strands, np.float32)
    if f_bust is None:
        return StrandSet.from_array(arr)
    with torch.no_grad():
        sdf = f_bust.query(torch.as_tensor(arr, device=f_bust.device)).cpu().numpy()
    inside = sdf < -float(depth)
    first = np.where(inside.any(1), inside.argmax(1), arr.shape[1])
    keep = first >= 2
    return StrandSet.from_list([arr[i, : first[i]] for i in np.flatnonzero(keep)])


def write_strand_files(out_dir: str | Path, strands: StrandSet) -> dict[str, Path]:
    """``strands.hair``, ``strands.ply`` and ``strands.usdc`` in ``out_dir`` (each written atomically)."""
    from hairlib.io.strands import write_strands

    out = Path(out_dir)
    paths = {}
    for ext in ("hair", "ply", "usdc"):
        final = out / f"strands.{ext}"
        tmp = out / f"strands.tmp.{ext}"
        write_strands(tmp, strands)
        tmp.replace(final)
        paths[ext] = final
    return paths


def strand_stats(strands: StrandSet, f_bust: SDFGrid | None, roots_surface: np.ndarray | None = None) -> dict:
    """Checks of the issue: points inside the bust, root distance to the scalp, lengths (metres)."""
    from scipy.spatial import cKDTree

    from hairlib.io.strands import strand_lengths

    out: dict = {"num_strands": int(strands.num_strands), "num_points": int(len(strands.points))}
    if strands.num_strands == 0:
        return out
    lengths = strand_lengths(strands)
    out.update(mean_length_m=float(lengths.mean()), max_length_m=float(lengths.max()))
    if f_bust is not None:
        with torch.no_grad():
            sdf = f_bust.query(torch.as_tensor(strands.points, device=f_bust.device)).cpu().numpy()
        out.update(max_depth_inside_bust_m=float(max(0.0, -sdf.min())),
                   fraction_points_inside_bust=float((sdf < 0).mean()))
    if roots_surface is not None:
        d = cKDTree(roots_surface).query(strands.roots)[0]
        out["max_root_distance_to_scalp_m"] = float(d.max())
    return out
