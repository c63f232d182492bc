"""Strand files: read / write a StrandSet by file extension, and summarise one.

Supported: Cem Yuksel ``.hair``, USC-HairSalon ``.data``, ``.ply`` (vertex + edge, or the
Neural Haircut vertex-only layout), hairlib ``.npz``, ``.obj`` polylines and USD
BasisCurves (``.usd``/``.usdc`` crate, ``.usda`` ASCII). The format modules live in
``hairlib.io.strand_formats``; their docstrings give the byte layouts.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from hairlib.io.strand_formats._common import StrandFormatError
from hairlib.io.strand_formats.hair import read_hair, write_hair
from hairlib.io.strand_formats.npz import read_npz, write_npz
from hairlib.io.strand_formats.obj import read_obj, write_obj
from hairlib.io.strand_formats.ply import read_ply_strands, write_ply_strands, write_ply_vertex_only
from hairlib.io.strand_formats.usc_data import read_usc_data, write_usc_data
from hairlib.io.strand_formats.usd import read_usd, write_usd
from hairlib.io.strandset import StrandSet

__all__ = [
    "SUPPORTED_EXTENSIONS", "StrandFormatError", "describe_strands", "read_ply_strands", "read_strands",
    "write_ply_vertex_only", "write_strands",
]

SUPPORTED_EXTENSIONS: tuple[str, ...] = (".hair", ".data", ".ply", ".npz", ".obj", ".usd", ".usda", ".usdc")

_READERS: dict[str, Callable[[Path], StrandSet]] = {
    ".hair": read_hair, ".data": read_usc_data, ".ply": read_ply_strands, ".npz": read_npz,
    ".obj": read_obj, ".usd": read_usd, ".usda": read_usd, ".usdc": read_usd,
}


def _extension(path: Path, fmt: str | None, what: str) -> str:
    ext = ("." + fmt.lower().lstrip(".")) if fmt else path.suffix.lower()
    if ext not in SUPPORTED_EXTENSIONS:
        given = f"format {fmt!r}" if fmt else f"extension {path.suffix!r}"
        raise ValueError(f"{path}: cannot {what} strands with {given}; supported: {', '.join(SUPPORTED_EXTENSIONS)}")
    return ext


def read_strands(path: str | Path) -> StrandSet:
    """Read a strand file, choosing the reader by extension (case-insensitive).

    ``.ply`` without edges is read as the vertex-only layout with 100 points per strand;
    use ``read_ply_strands(path, points_per_strand)`` for other lengths.

    Raises:
        ValueError: unknown extension (the message lists the supported ones).
        FileNotFoundError: no such file.
        StrandFormatError: malformed file (message names the file and the byte offset or line).
    """
    path = Path(path)
    ext = _extension(path, None, "read")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such strand file")
    return _READERS[ext](path)


def write_strands(path: str | Path, strands: StrandSet, *, fmt: str | None = None) -> Path:
    """Write ``strands`` to ``path`` in the format of its extension, or of ``fmt``.

    Args:
        path: output file; its parent directory must exist.
        strands: the hairstyle, metres.
        fmt: override, one of the extensions with or without the dot ("hair", ".usda", ...);
            the file is then written at ``path`` exactly, whatever its suffix.
    Returns:
        ``path`` as a Path. ``.ply`` is written with edges (``write_ply_vertex_only`` gives the
        Neural Haircut layout). Formats without per-point attributes (.data, .ply, .obj) drop them.
    Raises:
        ValueError: unknown format, or strands the format cannot hold (.hair: > 65536 points).
    """
    path = Path(path)
    if not isinstance(strands, StrandSet):
        raise ValueError(f"{path}: write_strands expects a StrandSet, got {type(strands).__name__}")
    ext = _extension(path, fmt, "write")
    if ext in (".usd", ".usda", ".usdc"):
        enc = {".usda": "usda", ".usdc": "usdc"}.get(ext, "usda" if path.suffix.lower() == ".usda" else "usdc")
        return write_usd(path, strands, encoding=enc)
    writer = {".hair": write_hair, ".data": write_usc_data, ".ply": write_ply_strands,
              ".npz": write_npz, ".obj": write_obj}[ext]
    return writer(path, strands)


def strand_lengths(strands: StrandSet) -> np.ndarray:
    """(N,) float64 arc length of every strand, in the file's units (metres)."""
    if strands.num_strands == 0:
        return np.zeros(0)
    seg = np.linalg.norm(np.diff(strands.points.astype(np.float64), axis=0), axis=1)
    ends = np.cumsum(strands.counts) - 1  # index of each tip
    seg[ends[:-1]] = 0.0  # the jump from a tip to the next root is no segment
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    return cum[ends] - cum[strands.offsets]


def describe_strands(strands: StrandSet) -> dict:
    """A JSON-ready summary for ``hairlib info``.

    Returns:
        dict with num_strands, num_points, points_per_strand_{min,median,max},
        strand_length_mm_{min,median,max}, bbox_min_m / bbox_max_m ([x, y, z] metres, None
        when empty), has_thickness, has_transparency, has_colors, thickness_mm_median
        (None without thickness), info.
    """
    n = strands.num_strands
    c = strands.counts
    lengths_mm = strand_lengths(strands) * 1000.0
    stat = lambda a, f: float(f(a)) if a.size else 0.0  # noqa: E731
    pts = strands.points
    return {
        "num_strands": n,
        "num_points": int(len(pts)),
        "points_per_strand_min": int(c.min()) if n else 0,
        "points_per_strand_median": stat(c, np.median),
        "points_per_strand_max": int(c.max()) if n else 0,
        "strand_length_mm_min": stat(lengths_mm, np.min),
        "strand_length_mm_median": stat(lengths_mm, np.median),
        "strand_length_mm_max": stat(lengths_mm, np.max),
        "bbox_min_m": pts.min(0).astype(float).tolist() if len(pts) else None,
        "bbox_max_m": pts.max(0).astype(float).tolist() if len(pts) else None,
        "has_thickness": strands.thickness is not None,
        "has_transparency": strands.transparency is not None,
        "has_colors": strands.colors is not None,
        "thickness_mm_median": float(np.median(strands.thickness)) * 1000.0 if strands.thickness is not None and len(pts) else None,
        "info": strands.info,
    }
