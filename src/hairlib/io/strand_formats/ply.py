"""PLY strands: a small numpy PLY reader (ascii, binary_little_endian) and writer.

Two layouts are understood on read:
  * vertex + ``edge`` (vertex1, vertex2): strands are the chains of edges (Blender 3.4
    imports and exports loose edges this way); vertices in no edge are 1-point strands;
  * vertex only (x, y, z float), as written by Neural Haircut / GaussianHaircut: a fixed
    number of points per strand (default 100), strand after strand, root first.
Writing produces binary_little_endian with vertex (x, y, z float32) and edge
(vertex1, vertex2 int32), or the vertex-only layout for uniform strands.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hairlib.io.strandset import StrandSet

from ._common import StrandFormatError, chain_segments, strands_from_index_lists

PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


class _Element:
    def __init__(self, name: str, count: int) -> None:
        self.name, self.count = name, count
        self.props: list[tuple[str, str, str | None]] = []  # (name, value dtype, list-count dtype or None)


def _parse_header(data: bytes, path: Path) -> tuple[str, list[_Element], int, int]:
    """(format, elements, byte offset of the body, number of header lines)."""
    if not data.startswith(b"ply"):
        raise StrandFormatError(f"{path}: line 1: expected 'ply' magic, got {data[:16]!r}")
    end = data.find(b"end_header")
    if end < 0:
        raise StrandFormatError(f"{path}: no 'end_header' line in the PLY header")
    nl = data.find(b"\n", end)
    body = len(data) if nl < 0 else nl + 1
    lines = data[:body].decode("ascii", errors="replace").splitlines()
    fmt, elements = "", []
    for no, line in enumerate(lines, 1):
        tok = line.split()
        if not tok or tok[0] in ("ply", "comment", "obj_info", "end_header"):
            continue
        if tok[0] == "format" and len(tok) >= 2:
            fmt = tok[1]
        elif tok[0] == "element" and len(tok) == 3 and tok[2].isdigit():
            elements.append(_Element(tok[1], int(tok[2])))
        elif tok[0] == "property" and elements and tok[-1] in [p[0] for p in elements[-1].props]:
            raise StrandFormatError(f"{path}: line {no}: duplicate property {tok[-1]!r} in element '{elements[-1].name}'")
        elif tok[0] == "property" and elements and len(tok) == 3 and tok[1] in PLY_TYPES:
            elements[-1].props.append((tok[2], PLY_TYPES[tok[1]], None))
        elif (tok[0] == "property" and elements and len(tok) == 5 and tok[1] == "list"
              and tok[2] in PLY_TYPES and tok[3] in PLY_TYPES):
            elements[-1].props.append((tok[4], PLY_TYPES[tok[3]], PLY_TYPES[tok[2]]))
        else:
            raise StrandFormatError(f"{path}: line {no}: cannot parse PLY header line {line!r}")
    if fmt == "binary_big_endian":
        raise StrandFormatError(f"{path}: binary_big_endian PLY is not supported (use ascii or binary_little_endian)")
    if fmt not in ("ascii", "binary_little_endian"):
        raise StrandFormatError(f"{path}: unknown PLY format {fmt!r}, expected ascii or binary_little_endian")
    return fmt, elements, body, len(lines)


def _take(data: bytes, dtype: str, k: int, offset: int, what: str) -> np.ndarray:
    """k little-endian values of ``dtype`` at ``offset``; StrandFormatError if the file is too short."""
    size = np.dtype(dtype).itemsize * k
    if k < 0 or offset + size > len(data):
        raise StrandFormatError(f"{what}: truncated at byte offset {offset}: need {size} bytes, file ends at byte {len(data)}")
    return np.frombuffer(data, "<" + dtype, k, offset).copy()


def _read_binary(data: bytes, elements: list[_Element], offset: int, path: Path) -> dict[str, dict]:
    out: dict[str, dict] = {}
    for el in elements:
        if all(lt is None for _, _, lt in el.props):
            dt = np.dtype([(n, "<" + t) for n, t, _ in el.props])
            need = dt.itemsize * el.count
            if offset + need > len(data):
                raise StrandFormatError(
                    f"{path}: truncated at byte offset {offset}: element '{el.name}' needs {need} bytes "
                    f"({el.count} x {dt.itemsize}) but the file ends at byte {len(data)}"
                )
            rows = np.frombuffer(data, dtype=dt, count=el.count, offset=offset)
            out[el.name] = {n: rows[n].copy() for n, _, _ in el.props}
            offset += need
            continue
        cols: dict[str, list] = {n: [] for n, _, _ in el.props}
        for row in range(el.count):
            for n, t, lt in el.props:
                k = 1
                if lt:
                    k = int(_take(data, lt, 1, offset, f"{path}: element '{el.name}' row {row} list '{n}' length")[0])
                    offset += np.dtype(lt).itemsize
                vals = _take(data, t, k, offset, f"{path}: element '{el.name}' row {row} property '{n}'")
                cols[n].append(vals if lt else vals[0])
                offset += np.dtype(t).itemsize * k
        out[el.name] = {n: (v if lt else np.array(v)) for (n, _, lt), v in zip(el.props, cols.values())}
    return out


def _read_ascii(data: bytes, elements: list[_Element], offset: int, first_line: int, path: Path) -> dict[str, dict]:
    text = data[offset:].decode("ascii", errors="replace").splitlines()
    lines = [(first_line + i, ln) for i, ln in enumerate(text) if ln.strip()]
    pos, out = 0, {}
    for el in elements:
        rows = lines[pos : pos + el.count]
        if len(rows) < el.count:
            raise StrandFormatError(
                f"{path}: line {first_line + len(text)}: file ends after {len(rows)} of {el.count} '{el.name}' rows"
            )
        pos += el.count
        if all(lt is None for _, _, lt in el.props):
            k = len(el.props)
            try:
                vals = np.array(" ".join(r for _, r in rows).split(), dtype=np.float64)
                ok = vals.size == k * el.count
            except ValueError:
                ok = False
            if not ok:
                for no, r in rows:
                    tok = r.split()
                    try:
                        [float(t) for t in tok]
                    except ValueError:
                        tok = []
                    if len(tok) != k:
                        raise StrandFormatError(f"{path}: line {no}: expected {k} numbers for element '{el.name}', got {r!r}")
            vals = vals.reshape(el.count, k)
            out[el.name] = {n: vals[:, j].astype(t) for j, (n, t, _) in enumerate(el.props)}
            continue
        cols: dict[str, list] = {n: [] for n, _, _ in el.props}
        for no, r in rows:
            tok, j = r.split(), 0
            try:
                for n, t, lt in el.props:
                    if lt:
                        k = int(tok[j])
                        cols[n].append(np.array(tok[j + 1 : j + 1 + k], dtype=np.float64).astype(t))
                        if len(cols[n][-1]) != k:
                            raise IndexError
                        j += 1 + k
                    else:
                        cols[n].append(float(tok[j]))
                        j += 1
            except (IndexError, ValueError):
                raise StrandFormatError(f"{path}: line {no}: cannot parse '{el.name}' row {r!r}") from None
        out[el.name] = {n: (v if lt else np.array(v, dtype=t)) for (n, t, lt), v in zip(el.props, cols.values())}
    return out


def read_ply_elements(path: str | Path) -> dict[str, dict[str, np.ndarray | list]]:
    """Parse a PLY file: {element name: {property name: (count,) array, or list of arrays for list properties}}."""
    path = Path(path)
    data = path.read_bytes()
    fmt, elements, body, nlines = _parse_header(data, path)
    if fmt == "ascii":
        return _read_ascii(data, elements, body, nlines + 1, path)
    return _read_binary(data, elements, body, path)


def read_ply_strands(path: str | Path, points_per_strand: int = 100) -> StrandSet:
    """Read strands from a PLY file (see the module docstring for the two layouts).

    Args:
        path: .ply file, ascii or binary_little_endian.
        points_per_strand: points per strand of the vertex-only layout (ignored with edges).
    Returns:
        StrandSet in the file's units; colours from vertex red/green/blue if present
        (uchar scaled by 1/255).
    Raises:
        StrandFormatError: unparsable or truncated file, faces without edges, branching or
            cyclic edges, or a vertex count that is not a multiple of ``points_per_strand``.
    """
    path = Path(path)
    els = read_ply_elements(path)
    v = els.get("vertex")
    if v is None or not all(k in v for k in "xyz"):
        raise StrandFormatError(f"{path}: PLY has no 'vertex' element with x, y, z properties")
    pts = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float32)
    nv = len(pts)
    colors = None
    if all(k in v for k in ("red", "green", "blue")):
        c = np.stack([v["red"], v["green"], v["blue"]], axis=1)
        colors = (c.astype(np.float32) / 255.0) if c.dtype == np.uint8 else c.astype(np.float32)
    if "edge" in els:
        e = els["edge"]
        if "vertex1" not in e or "vertex2" not in e:
            raise StrandFormatError(f"{path}: PLY 'edge' element needs vertex1 and vertex2 properties")
        edges = np.stack([e["vertex1"], e["vertex2"]], axis=1).astype(np.int64)
        return _strands_from_edges(pts, colors, edges, f"{path}: element 'edge'")
    if "face" in els and els["face"]:
        nf = len(next(iter(els["face"].values())))
        if nf:
            raise StrandFormatError(f"{path}: PLY has {nf} faces and no 'edge' element: a mesh, not strands")
    if points_per_strand < 1 or nv % points_per_strand:
        raise StrandFormatError(
            f"{path}: vertex-only PLY with {nv} vertices is not a whole number of strands of "
            f"{points_per_strand} points (pass points_per_strand=... to read_ply_strands)"
        )
    counts = np.full(nv // points_per_strand, points_per_strand, dtype=np.int64)
    return StrandSet(pts, counts, colors=colors)


def _strands_from_edges(pts: np.ndarray, colors: np.ndarray | None, edges: np.ndarray, where: str) -> StrandSet:
    nv = len(pts)
    if edges.size and (edges.min() < 0 or edges.max() >= nv):
        bad = int(np.nonzero((edges < 0).any(1) | (edges >= nv).any(1))[0][0])
        raise StrandFormatError(f"{where}: edge {bad} = {edges[bad].tolist()} refers to a vertex outside 0..{nv - 1}")
    a = edges[:, 0]
    if np.all(edges[:, 1] == a + 1) and (a.size == 0 or np.bincount(a).max() == 1):
        # fast path: every strand is a run of consecutive vertices (what write_ply_strands writes)
        linked = np.zeros(max(nv - 1, 0), dtype=bool)
        linked[a] = True
        starts = np.concatenate([[0], np.nonzero(~linked)[0] + 1]) if nv else np.zeros(0, np.int64)
        counts = np.diff(np.concatenate([starts, [nv]]))
        return StrandSet(pts, counts, colors=colors)
    chains = [c for _, c in chain_segments(edges, nv, where)]
    used = np.zeros(nv, dtype=bool)
    for c in chains:
        used[c] = True
    chains += [np.array([i], dtype=np.int64) for i in np.nonzero(~used)[0]]
    chains.sort(key=lambda c: int(c.min()))
    p, counts = strands_from_index_lists(pts, chains)
    cols = None if colors is None else colors[np.concatenate(chains)]
    return StrandSet(p, counts, colors=cols)


def _write_ply(path: Path, points: np.ndarray, edges: np.ndarray | None, comment: str) -> Path:
    head = ["ply", "format binary_little_endian 1.0", f"comment {comment}", f"element vertex {len(points)}",
            "property float x", "property float y", "property float z"]
    if edges is not None:
        head += [f"element edge {len(edges)}", "property int vertex1", "property int vertex2"]
    head.append("end_header")
    with path.open("wb") as f:
        f.write(("\n".join(head) + "\n").encode("ascii"))
        f.write(np.ascontiguousarray(points, dtype="<f4").tobytes())
        if edges is not None:
            f.write(np.ascontiguousarray(edges, dtype="<i4").tobytes())
    return path


def write_ply_strands(path: str | Path, strands: StrandSet) -> Path:
    """Write binary_little_endian PLY: vertex (x, y, z float32) + edge (vertex1, vertex2 int32).

    Edges join consecutive points of each strand, root to tip; 1-point strands are lone vertices.
    """
    if len(strands.points) >= 2**31:
        raise ValueError(f"{path}: {len(strands.points)} points do not fit int32 edge indices")
    idx = np.arange(len(strands.points), dtype=np.int64)
    last = np.cumsum(strands.counts) - 1
    keep = np.ones(len(idx), dtype=bool)
    keep[last] = False
    a = idx[keep]
    edges = np.stack([a, a + 1], axis=1)
    return _write_ply(Path(path), strands.points, edges, f"hairlib strands: {strands.num_strands} strands")


def write_ply_vertex_only(path: str | Path, strands: StrandSet) -> Path:
    """Write the Neural Haircut vertex-only layout (x, y, z float32, strand after strand).

    Raises:
        ValueError: strands have different point counts (resample first).
    """
    if strands.num_strands and not strands.is_uniform:
        raise ValueError(
            f"{path}: the vertex-only PLY layout needs the same number of points in every strand, "
            f"got {int(strands.counts.min())}..{int(strands.counts.max())}; resample_strands first"
        )
    n = int(strands.counts[0]) if strands.num_strands else 0
    return _write_ply(Path(path), strands.points, None, f"hairlib strands: {strands.num_strands} x {n} points")

