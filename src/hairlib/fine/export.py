"""Final strands of Stage II: one strand per scalp texel of Z_geom (up to ``export_strands``), in metres,
trimmed where they enter the bust and cut at the longest strand the hair volume makes plausible,
written as ``.hair``, ``.ply`` and ``.usdc``."""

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


def trim_to_length(strands: StrandSet, max_length: float) -> tuple[StrandSet, int]:
    """Cut every strand of ``strands`` (metres) at arc length ``max_length`` metres from its root: the
    points up to it are kept and a last point is interpolated on the segment that crosses it.

    Returns:
        the cut strands (order kept) and how many were cut.
    """
    if not max_length > 0:
        raise ValueError(f"fine/export.py: max_length must be > 0, got {max_length}")
    out, cut = [], 0
    for i in range(strands.num_strands):
        p = np.asarray(strands.strand(i), np.float32)
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        if s[-1] <= max_length + 1e-7:  # within float32 rounding of l_max: a strand cut before stays whole
            out.append(p)
            continue
        k = int(np.searchsorted(s, max_length, side="right"))  # s[k-1] <= max_length < s[k]
        rest = max_length - s[k - 1]
        if rest <= 1e-7:  # the cut falls on point k-1 (to float32 rounding): no second point there
            out.append(p[:k])
        else:
            end = p[k - 1] + (rest / max(seg[k - 1], 1e-12)) * (p[k] - p[k - 1])
            out.append(np.concatenate([p[:k], end[None]], 0))
        cut += 1
    return StrandSet.from_list(out), cut


def export_max_length(f_hair: SDFGrid, root_points: np.ndarray, cfg) -> float:
    """l_max of the export's length cut (metres): ``cfg.max_length_factor`` x the ``cfg.extent_quantile``
    extent of f_hair from the (M, 3) metre scalp ``root_points`` (:func:`hairlib.fine.losses.plausible_max_length`)."""
    from .losses import plausible_max_length

    return plausible_max_length(f_hair, np.asarray(root_points), cfg.max_length_factor, cfg.extent_quantile)


def cut_for_export(strands: np.ndarray, f_bust: SDFGrid | None, f_hair: SDFGrid, root_points: np.ndarray,
                   cfg) -> tuple[StrandSet, dict]:
    """The rule's cuts of decoded (N, L, 3) metre strands: before the first point deeper than
    ``cfg.bust_trim_depth`` inside f_bust (:func:`trim_inside_bust`), then, with ``cfg.length_trim``,
    at the plausible maximum length of f_hair's volume seen from the (M, 3) metre scalp
    ``root_points`` (:func:`trim_to_length`).

    Returns:
        the strands and ``{"export_max_length_m", "strands_cut_at_max_length"}`` (empty without the cut).
    Raises:
        ValueError: no strand is left after the bust cut.
    """
    out = trim_inside_bust(strands, f_bust, cfg.bust_trim_depth)
    if out.num_strands == 0:
        raise ValueError("fine export: no strand left after trimming inside the bust")
    info: dict = {}
    if cfg.length_trim:
        l_max = export_max_length(f_hair, root_points, cfg)
        out, n_cut = trim_to_length(out, l_max)
        info = {"export_max_length_m": l_max, "strands_cut_at_max_length": n_cut}
    return out, info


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
