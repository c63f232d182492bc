"""Wavefront ``.obj`` polylines: ``v x y z`` lines and one ``l i1 ... in`` line per strand.

Indices are 1-based (negative ones count back from the last vertex read). On read, ``l``
lines with three or more indices are strands as written; ``l`` lines with exactly two
indices are segments and are chained into strands; ``p i`` lines are 1-point strands (the
writer uses ``p`` for them, since ``l`` needs two vertices). Other statements are ignored.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from hairlib.io.strandset import StrandSet

from ._common import StrandFormatError, chain_segments


def _indices(tokens: list[str], nverts: int, path: Path, lineno: int) -> list[int]:
    out = []
    for t in tokens:
        try:
            i = int(t.split("/", 1)[0])
        except ValueError:
            raise StrandFormatError(f"{path}: line {lineno}: bad vertex index {t!r}") from None
        if i == 0:
            raise StrandFormatError(f"{path}: line {lineno}: vertex index 0 (OBJ indices are 1-based)")
        out.append(i - 1 if i > 0 else nverts + i)
    return out


def read_obj(path: str | Path) -> StrandSet:
    """Read polylines from an ``.obj`` file (see the module docstring).

    Raises:
        StrandFormatError: unparsable ``v``/``l``/``p`` line, index out of range, no
            polylines, or branching/cyclic 2-index segments; the message gives the line number.
    """
    path = Path(path)
    verts: list[list[float]] = []
    strands: list[tuple[int, list[int]]] = []  # (line number, 0-based vertex indices)
    segs: list[list[int]] = []
    seg_lines: list[int] = []
    with path.open("r", encoding="utf-8", errors="replace") as f:
        for lineno, line in enumerate(f, 1):
            tok = line.split()
            if not tok:
                continue
            if tok[0] == "v":
                try:
                    verts.append([float(t) for t in tok[1:4]])
                except ValueError:
                    verts.append([])
                if len(verts[-1]) != 3:
                    raise StrandFormatError(f"{path}: line {lineno}: expected 'v x y z', got {line.strip()!r}")
            elif tok[0] == "l":
                idx = _indices(tok[1:], len(verts), path, lineno)
                if len(idx) < 2:
                    raise StrandFormatError(f"{path}: line {lineno}: 'l' needs at least 2 vertex indices")
                if len(idx) == 2:
                    segs.append(idx)
                    seg_lines.append(lineno)
                else:
                    strands.append((lineno, idx))
            elif tok[0] == "p":
                strands.extend((lineno, [i]) for i in _indices(tok[1:], len(verts), path, lineno))
    nv = len(verts)
    for lineno, idx in strands + list(zip(seg_lines, segs)):
        bad = [i for i in idx if not 0 <= i < nv]
        if bad:
            raise StrandFormatError(f"{path}: line {lineno}: vertex index {bad[0] + 1} outside 1..{nv}")
    if segs:
        for first, chain in chain_segments(np.array(segs), nv, f"{path}: 2-index 'l' segments"):
            strands.append((seg_lines[first], chain.tolist()))
    if not strands and nv == 0:
        return StrandSet(np.zeros((0, 3), np.float32), np.zeros(0, np.int64))
    if not strands:
        raise StrandFormatError(f"{path}: {nv} vertices but no 'l' or 'p' elements: no strands in this OBJ file")
    strands.sort(key=lambda s: s[0])
    idx = np.concatenate([np.asarray(s, dtype=np.int64) for _, s in strands])
    pts = np.asarray(verts, dtype=np.float32).reshape(-1, 3)[idx]
    return StrandSet(pts, np.array([len(s) for _, s in strands], dtype=np.int64))


def write_obj(path: str | Path, strands: StrandSet) -> Path:
    """Write ``v`` lines (float32 exact, ``%.9g``) and one ``l`` line per strand (``p`` for 1-point strands)."""
    path = Path(path)
    buf = io.StringIO()
    buf.write(f"# hairlib strands: {strands.num_strands} strands, {len(strands.points)} points, metres\n")
    if strands.info:
        buf.write("# " + " ".join(strands.info.splitlines()) + "\n")
    np.savetxt(buf, strands.points.astype(np.float64), fmt="v %.9g %.9g %.9g")
    for o, c in zip(strands.offsets.tolist(), strands.counts.tolist()):
        buf.write(("l " if c > 1 else "p ") + " ".join(map(str, range(o + 1, o + c + 1))) + "\n")
    path.write_text(buf.getvalue(), encoding="utf-8")
    return path
