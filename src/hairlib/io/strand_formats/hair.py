"""Cem Yuksel's ``.hair`` binary format (http://www.cemyuksel.com/research/hairmodels/).

Layout (little-endian): a 128-byte header ``<4sIIIIff3f88s`` = signature b"HAIR", number of
strands N, total number of points P, bit flags (bit0 segments array, bit1 points, bit2
thickness, bit3 transparency, bit4 colour), default segments, default thickness, default
transparency, default colour (3 float32), 88-byte file information string. Then, only for
the flagged arrays and in this order: segments (N uint16, points per strand = segments + 1),
points (P x 3 float32), thickness (P float32), transparency (P float32), colour (P x 3 float32).

Coordinates are taken as stored (no unit conversion); hairlib writes metres.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from hairlib.io.strandset import StrandSet

from ._common import BinaryCursor, StrandFormatError

HEADER = struct.Struct("<4sIIIIff3f88s")
SIGNATURE = b"HAIR"
FLAG_SEGMENTS, FLAG_POINTS, FLAG_THICKNESS, FLAG_TRANSPARENCY, FLAG_COLORS = 1, 2, 4, 8, 16
MAX_POINTS_PER_STRAND = 65536  # segments are stored as uint16
DEFAULT_THICKNESS_M = 1e-4
DEFAULT_TRANSPARENCY = 0.0
DEFAULT_COLOR = (0.0, 0.0, 0.0)


def read_hair(path: str | Path) -> StrandSet:
    """Read a ``.hair`` file.

    Arrays absent from the file take the header defaults: every strand then has
    ``default segments + 1`` points, and thickness / transparency / colour are filled with
    the default values (the format always defines them, so they are always returned).

    Raises:
        StrandFormatError: wrong signature, truncated file, no points array, or segment
            counts that disagree with the point count; the message gives the byte offset.
    """
    path = Path(path)
    cur = BinaryCursor(path.read_bytes(), path)
    sig, n, p, flags, dseg, dthick, dtrans, dr, dg, db, info = HEADER.unpack(cur.take(HEADER.size, "header"))
    if sig != SIGNATURE:
        raise StrandFormatError(f"{path}: wrong signature {sig!r} at byte offset 0, expected {SIGNATURE!r}")
    if not flags & FLAG_POINTS:
        raise StrandFormatError(f"{path}: header flags {flags:#x} at byte offset 12 have no points array (bit 1)")
    if flags & FLAG_SEGMENTS:
        seg_offset = cur.offset
        counts = cur.array("<u2", n, f"segments array ({n} uint16)").astype(np.int64) + 1
        if int(counts.sum()) != p:
            raise StrandFormatError(
                f"{path}: the segments array at byte offset {seg_offset} implies {int(counts.sum())} points "
                f"(sum of segments + 1) but the header at byte offset 8 says {p}"
            )
    else:
        counts = np.full(n, dseg + 1, dtype=np.int64)
        if n * (dseg + 1) != p:
            raise StrandFormatError(
                f"{path}: {n} strands x (default segments {dseg} at byte offset 16 + 1) = {n * (dseg + 1)} points "
                f"but the header at byte offset 8 says {p}"
            )
    points = cur.array("<f4", 3 * p, f"points array ({p} x 3 float32)").reshape(p, 3)
    thickness = (
        cur.array("<f4", p, f"thickness array ({p} float32)") if flags & FLAG_THICKNESS else np.full(p, dthick, np.float32)
    )
    transparency = (
        cur.array("<f4", p, f"transparency array ({p} float32)")
        if flags & FLAG_TRANSPARENCY
        else np.full(p, dtrans, np.float32)
    )
    colors = (
        cur.array("<f4", 3 * p, f"colour array ({p} x 3 float32)").reshape(p, 3)
        if flags & FLAG_COLORS
        else np.tile(np.array([dr, dg, db], np.float32), (p, 1))
    )
    text = info.split(b"\0", 1)[0].decode("utf-8", errors="ignore")
    return StrandSet(points, counts, thickness, transparency, colors, info=text)


def write_hair(path: str | Path, strands: StrandSet) -> Path:
    """Write a ``.hair`` file.

    The segments array is written unless all strands have the same point count (then the
    header's default segments holds it); thickness / transparency / colour arrays are written
    when ``strands`` has them, else the header defaults are 1e-4 m, 0 and black. ``strands.info``
    goes to the 88-byte information field (UTF-8, cut to 87 bytes, NUL-terminated).

    Raises:
        ValueError: a strand has more than 65536 points (not representable as uint16 segments).
    """
    path = Path(path)
    counts = strands.counts
    if counts.size and int(counts.max()) > MAX_POINTS_PER_STRAND:
        i = int(np.argmax(counts))
        raise ValueError(
            f"{path}: strand {i} has {int(counts[i])} points; the .hair format stores at most "
            f"{MAX_POINTS_PER_STRAND} points (65535 uint16 segments) per strand"
        )
    uniform = strands.is_uniform
    flags = FLAG_POINTS | (0 if uniform else FLAG_SEGMENTS)
    flags |= FLAG_THICKNESS if strands.thickness is not None else 0
    flags |= FLAG_TRANSPARENCY if strands.transparency is not None else 0
    flags |= FLAG_COLORS if strands.colors is not None else 0
    dseg = int(counts[0]) - 1 if uniform else 0
    info = strands.info.encode("utf-8")[:87]
    header = HEADER.pack(
        SIGNATURE, strands.num_strands, len(strands.points), flags, dseg,
        DEFAULT_THICKNESS_M, DEFAULT_TRANSPARENCY, *DEFAULT_COLOR, info,
    )
    with path.open("wb") as f:
        f.write(header)
        if flags & FLAG_SEGMENTS:
            f.write((counts - 1).astype("<u2").tobytes())
        f.write(strands.points.astype("<f4").tobytes())
        for arr in (strands.thickness, strands.transparency, strands.colors):
            if arr is not None:
                f.write(arr.astype("<f4").tobytes())
    return path
