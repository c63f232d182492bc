"""USC-HairSalon ``.data`` binary format (Hu et al. 2015 database).

Layout (little-endian): int32 number of strands N, then per strand an int32 number of
points n_i followed by n_i x 3 float32 xyz. Strands of a single point occur in the real
data (scalp samples without hair) and are kept.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from hairlib.io.strandset import StrandSet

from ._common import BinaryCursor, StrandFormatError


def read_usc_data(path: str | Path) -> StrandSet:
    """Read a ``.data`` file into a StrandSet (coordinates as stored).

    Raises:
        StrandFormatError: truncated file, negative / zero point count, or trailing bytes;
            the message gives the byte offset.
    """
    path = Path(path)
    cur = BinaryCursor(path.read_bytes(), path)
    (n,) = struct.unpack("<i", cur.take(4, "strand count (int32)"))
    if n < 0:
        raise StrandFormatError(f"{path}: negative strand count {n} at byte offset 0")
    counts: list[int] = []
    chunks: list[np.ndarray] = []
    for i in range(n):
        at = cur.offset
        (c,) = struct.unpack("<i", cur.take(4, f"point count (int32) of strand {i}"))
        if c < 1:
            raise StrandFormatError(f"{path}: strand {i} has point count {c} at byte offset {at}, expected >= 1")
        chunks.append(np.frombuffer(cur.take(12 * c, f"{c} x 3 float32 points of strand {i}"), dtype="<f4"))
        counts.append(c)
    cur.expect_end()
    pts = np.concatenate(chunks).reshape(-1, 3) if chunks else np.zeros((0, 3), np.float32)
    return StrandSet(pts, np.array(counts, dtype=np.int64))


def write_usc_data(path: str | Path, strands: StrandSet) -> Path:
    """Write a StrandSet as a ``.data`` file (per-point attributes are not stored)."""
    path = Path(path)
    parts = [struct.pack("<i", strands.num_strands)]
    for c, s in zip(strands.counts.tolist(), strands.split()):
        parts.append(struct.pack("<i", c))
        parts.append(s.astype("<f4").tobytes())
    path.write_bytes(b"".join(parts))
    return path
