"""hairlib's own ``.npz`` strand archive.

Arrays: ``points`` (P, 3) float32 metres, ``counts`` (N,) int, optional per-point
``thickness`` (P,), ``transparency`` (P,), ``colors`` (P, 3), optional 0-d string ``info``.
An archive holding a single ``strands`` (N, L, 3) array is accepted on read as well.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from hairlib.io.strandset import StrandSet

from ._common import StrandFormatError

OPTIONAL = ("thickness", "transparency", "colors")


def read_npz(path: str | Path) -> StrandSet:
    """Read a strand ``.npz`` archive (no pickles are loaded).

    Raises:
        StrandFormatError: not an npz, missing ``points``/``counts`` (and no ``strands``),
            wrong shapes, or attribute lengths that disagree; the message names the key.
    """
    path = Path(path)
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise StrandFormatError(f"{path}: not a readable .npz archive ({exc})") from None
    with z:
        keys = set(z.files)
        try:
            if "points" not in keys and "strands" in keys:
                arr = z["strands"]
                if arr.ndim != 3 or arr.shape[-1] != 3:
                    raise StrandFormatError(f"{path}: key 'strands' has shape {arr.shape}, expected (N, L, 3)")
                return StrandSet.from_array(arr)
            for key in ("points", "counts"):
                if key not in keys:
                    raise StrandFormatError(f"{path}: missing key '{key}' (have {sorted(keys)}); expected "
                                            "'points' and 'counts', or a single 'strands' (N, L, 3)")
            points, counts = z["points"], z["counts"]
            if points.ndim != 2 or points.shape[1] != 3:
                raise StrandFormatError(f"{path}: key 'points' has shape {points.shape}, expected (P, 3)")
            if counts.ndim != 1 or not np.issubdtype(counts.dtype, np.integer):
                raise StrandFormatError(f"{path}: key 'counts' has shape {counts.shape} dtype {counts.dtype}, "
                                        "expected (N,) integers")
            extra = {k: z[k] for k in OPTIONAL if k in keys}
            info = str(z["info"]) if "info" in keys else ""
            return StrandSet(points, counts, info=info, **extra)
        except StrandFormatError:
            raise
        except ValueError as exc:
            raise StrandFormatError(f"{path}: inconsistent arrays: {exc}") from None


def write_npz(path: str | Path, strands: StrandSet) -> Path:
    """Write ``strands`` as a compressed ``.npz`` (exactly at ``path``, whatever its suffix)."""
    path = Path(path)
    arrays = {"points": strands.points, "counts": strands.counts, "info": np.array(strands.info)}
    arrays.update({k: getattr(strands, k) for k in OPTIONAL if getattr(strands, k) is not None})
    with path.open("wb") as f:
        np.savez_compressed(f, **arrays)
    return path
