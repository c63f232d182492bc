"""Triangle meshes (OBJ, via trimesh for reading) and point clouds (binary PLY).

Vertex order is preserved on both read and write: region and landmark files (H3DS) and
per-vertex UVs (scalp texture space) index vertices by position in the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh


def read_mesh(path: str | Path) -> trimesh.Trimesh:
    """Read a triangle mesh without any processing (no merging, no reordering).

    OBJ files are parsed here (``v`` lines in file order, polygons fan-triangulated, negative
    indices resolved) so vertex indices always match the file; other formats (PLY, STL, OFF)
    go through ``trimesh.load(process=False, maintain_order=True)``.

    Args:
        path: mesh file; units are those of the file.
    Returns:
        trimesh.Trimesh with vertices in file order. For an OBJ whose ``vt`` lines align
        with its ``v`` lines (as :func:`write_mesh` writes them), ``mesh.visual.uv`` holds
        the (V, 2) per-vertex UVs.
    Raises:
        ValueError naming the file (and line for OBJ): missing, unreadable, not a single
        mesh, no faces, non-finite vertices, face index out of range.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: mesh file not found")
    if path.suffix.lower() == ".obj":
        mesh = _read_obj(path)
    else:
        try:
            mesh = trimesh.load(str(path), process=False, maintain_order=True, force="mesh")
        except Exception as e:  # noqa: BLE001 - any parser failure means a bad file
            raise ValueError(f"{path}: unreadable mesh ({e})") from e
        if not isinstance(mesh, trimesh.Trimesh):
            raise ValueError(f"{path}: expected a single triangle mesh, got {type(mesh).__name__}")
    if len(mesh.vertices) == 0 or len(mesh.faces) == 0:
        raise ValueError(f"{path}: mesh has {len(mesh.vertices)} vertices and {len(mesh.faces)} faces")
    if not np.all(np.isfinite(mesh.vertices)):
        raise ValueError(f"{path}: mesh has non-finite vertex coordinates")
    return mesh


def _read_obj(path: Path) -> trimesh.Trimesh:
    verts: list[list[str]] = []
    tex: list[list[str]] = []
    faces: list[tuple[int, int, int]] = []
    aligned = True  # every corner's vt index equals its v index
    try:
        lines = path.read_text(errors="strict").splitlines()
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not a text OBJ file (byte offset {e.start})") from e

    def resolve(tok: str, n: int, k: int) -> int:
        i = int(tok)
        i = n + i if i < 0 else i - 1
        if not 0 <= i < n:
            raise ValueError(f"{path}: line {k}: index {tok} out of range (1..{n})")
        return i

    for k, line in enumerate(lines, start=1):
        parts = line.split()
        if not parts:
            continue
        try:
            if parts[0] == "v":
                if len(parts) < 4:
                    raise ValueError
                verts.append(parts[1:4])
            elif parts[0] == "vt":
                tex.append((parts[1:3] + ["0"])[:2])
            elif parts[0] == "f":
                corners = [c.split("/") for c in parts[1:]]
                if len(corners) < 3:
                    raise ValueError
                vi = [resolve(c[0], len(verts), k) for c in corners]
                for c, i in zip(corners, vi):
                    if len(c) < 2 or not c[1] or resolve(c[1], len(tex), k) != i:
                        aligned = False
                faces += [(vi[0], vi[j], vi[j + 1]) for j in range(1, len(vi) - 1)]
        except ValueError as e:
            if str(e).startswith(str(path)):
                raise
            raise ValueError(f"{path}: line {k}: malformed {parts[0]!r} record: {line!r}") from None
    try:
        v = np.asarray(verts, dtype=np.float64).reshape(-1, 3)
        t = np.asarray(tex, dtype=np.float64).reshape(-1, 2)
    except ValueError as e:
        raise ValueError(f"{path}: non-numeric vertex or texture coordinate ({e})") from e
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    mesh = trimesh.Trimesh(vertices=v, faces=f, process=False, validate=False)
    if aligned and len(t) == len(v) and len(f):
        mesh.visual = trimesh.visual.TextureVisuals(uv=t)
    return mesh


def _check_vf(path: Path, vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise ValueError(f"{path}: vertices must be (V, 3) with V >= 1, got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{path}: vertices have non-finite entries")
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"{path}: faces must be an integer (F, 3) array, got {f.shape} {f.dtype}")
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        raise ValueError(f"{path}: face index out of range [0, {len(v)}): min {f.min()}, max {f.max()}")
    return v, f.astype(np.int64)


def write_mesh(path: str | Path, vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray | None = None) -> None:
    """Write a triangle mesh as OBJ, keeping vertex order.

    Args:
        vertices: (V, 3) positions (metres in our scenes; written as given).
        faces: (F, 3) int vertex indices, 0-based (written 1-based).
        uv: optional (V, 2) per-vertex texture coordinates; written as ``vt`` lines with the
            same index as the vertex (``f a/a b/b c/c``).
    """
    path = Path(path)
    v, f = _check_vf(path, vertices, faces)
    lines = ["# hairlib OBJ"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in v]
    if uv is not None:
        t = np.asarray(uv, dtype=np.float64)
        if t.shape != (len(v), 2) or not np.all(np.isfinite(t)):
            raise ValueError(f"{path}: uv must be finite (V, 2) = ({len(v)}, 2), got {t.shape}")
        lines += [f"vt {a:.9g} {b:.9g}" for a, b in t]
        lines += [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in f + 1]
    else:
        lines += [f"f {a} {b} {c}" for a, b, c in f + 1]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")


def write_points_ply(
    path: str | Path,
    points: np.ndarray,
    colors: np.ndarray | None = None,
    normals: np.ndarray | None = None,
) -> None:
    """Write a point cloud as binary little-endian PLY.

    Args:
        points: (N, 3) positions (float32 in the file).
        colors: optional (N, 3) uint8 RGB, or float in [0, 1] (scaled to 0..255).
        normals: optional (N, 3) float normals.
    """
    path = Path(path)
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or not np.all(np.isfinite(p)):
        raise ValueError(f"{path}: points must be finite (N, 3), got {p.shape}")
    n = len(p)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    cols = {"x": p[:, 0], "y": p[:, 1], "z": p[:, 2]}
    if normals is not None:
        nr = np.asarray(normals, dtype=np.float64)
        if nr.shape != (n, 3) or not np.all(np.isfinite(nr)):
            raise ValueError(f"{path}: normals must be finite ({n}, 3), got {nr.shape}")
        fields += [("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
        cols.update(nx=nr[:, 0], ny=nr[:, 1], nz=nr[:, 2])
    if colors is not None:
        c = np.asarray(colors)
        if c.shape != (n, 3):
            raise ValueError(f"{path}: colors must be ({n}, 3), got {c.shape}")
        if c.dtype != np.uint8:
            c = c.astype(np.float64)
            if not np.all(np.isfinite(c)) or c.min() < 0 or c.max() > 1:
                raise ValueError(f"{path}: float colors must be in [0, 1]")
            c = np.round(c * 255).astype(np.uint8)
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        cols.update(red=c[:, 0], green=c[:, 1], blue=c[:, 2])
    rec = np.empty(n, dtype=np.dtype(fields))
    for name, _ in fields:
        rec[name] = cols[name]
    ply_type = {"<f4": "float", "u1": "uchar"}
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {n}"]
    header += [f"property {ply_type[t]} {name}" for name, t in fields]
    header += ["end_header"]
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        fh.write(("\n".join(header) + "\n").encode("ascii"))
        fh.write(rec.tobytes())
