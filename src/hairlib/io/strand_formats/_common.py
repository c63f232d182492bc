"""Shared pieces of the strand file readers/writers: the error type, a bounds-checked
binary cursor, and recovery of strands from an unordered set of polyline segments."""

from __future__ import annotations

from pathlib import Path

import numpy as np


class StrandFormatError(ValueError):
    """A strand file is malformed.

    The message names the file, where the problem is (byte offset for binary formats,
    line number for text formats, key for archives) and what was expected.
    """


class BinaryCursor:
    """Sequential little-endian reader over an in-memory file that reports byte offsets.

    Args:
        data: the whole file content.
        path: the file name used in error messages.
    """

    def __init__(self, data: bytes, path: Path) -> None:
        self.data = memoryview(data)
        self.path = path
        self.offset = 0

    def take(self, nbytes: int, what: str) -> memoryview:
        """The next ``nbytes`` bytes; StrandFormatError naming ``what`` and the offset if the file ends."""
        if nbytes < 0:
            raise StrandFormatError(f"{self.path}: negative size {nbytes} for {what} at byte offset {self.offset}")
        end = self.offset + nbytes
        if end > len(self.data):
            raise StrandFormatError(
                f"{self.path}: truncated at byte offset {self.offset}: expected {nbytes} bytes of {what} "
                f"but the file ends at byte {len(self.data)}"
            )
        out = self.data[self.offset : end]
        self.offset = end
        return out

    def array(self, dtype: str, count: int, what: str) -> np.ndarray:
        """The next ``count`` items of ``dtype`` (a numpy dtype string such as '<f4') as a new array."""
        dt = np.dtype(dtype)
        return np.frombuffer(self.take(dt.itemsize * count, what), dtype=dt, count=count).copy()

    def expect_end(self) -> None:
        """StrandFormatError if bytes remain after the last expected field."""
        if self.offset != len(self.data):
            raise StrandFormatError(
                f"{self.path}: {len(self.data) - self.offset} unexpected trailing bytes at byte offset {self.offset} "
                f"(expected the file to end there)"
            )


def chain_segments(edges: np.ndarray, num_vertices: int, where: str) -> list[tuple[int, np.ndarray]]:
    """Recover polylines from segments (vertex-index pairs), e.g. PLY ``edge`` or OBJ 2-index ``l``.

    Every connected component must be a simple open chain (vertex degree <= 2, no cycle).
    A chain whose segments are all directed the same way (a -> b, b -> c, ...) starts at its
    source, so root-to-tip order is kept; otherwise it starts at its endpoint of lower index.

    Args:
        edges: (E, 2) int vertex indices, 0-based, each < num_vertices.
        num_vertices: number of vertices V.
        where: "file: element" text used in error messages.
    Returns:
        (index of the chain's first segment in ``edges``, int64 vertex indices root to tip)
        per chain, ordered by that first segment. Vertices in no segment are not returned.
    """
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if edges.size == 0:
        return []
    if edges.min() < 0 or edges.max() >= num_vertices:
        bad = int(np.nonzero((edges < 0) | (edges >= num_vertices))[0][0])
        raise StrandFormatError(f"{where}: segment {bad} refers to vertex {edges[bad].tolist()} outside 0..{num_vertices - 1}")
    loops = np.nonzero(edges[:, 0] == edges[:, 1])[0]
    if loops.size:
        raise StrandFormatError(f"{where}: segment {int(loops[0])} joins vertex {int(edges[loops[0], 0])} to itself")
    deg = np.bincount(edges.ravel(), minlength=num_vertices)
    if deg.max() > 2:
        v = int(np.argmax(deg))
        raise StrandFormatError(f"{where}: vertex {v} is shared by {int(deg[v])} segments; strands must be unbranched chains")
    out_deg = np.bincount(edges[:, 0], minlength=num_vertices)
    in_deg = np.bincount(edges[:, 1], minlength=num_vertices)
    nbr = np.full((num_vertices, 2), -1, dtype=np.int64)
    first_edge = np.full((num_vertices, 2), -1, dtype=np.int64)
    fill = np.zeros(num_vertices, dtype=np.int64)
    for e, (a, b) in enumerate(edges.tolist()):
        nbr[a, fill[a]], first_edge[a, fill[a]] = b, e
        fill[a] += 1
        nbr[b, fill[b]], first_edge[b, fill[b]] = a, e
        fill[b] += 1
    visited = np.zeros(num_vertices, dtype=bool)
    chains: list[tuple[int, np.ndarray]] = []
    nbr_l, deg_l = nbr.tolist(), deg.tolist()
    for start in np.nonzero(deg == 1)[0].tolist():
        if visited[start]:
            continue
        walk = [start]
        visited[start] = True
        prev, cur = -1, start
        while cur == start or deg_l[cur] == 2:
            a, b = nbr_l[cur]
            nxt = a if a != prev else b
            walk.append(nxt)
            visited[nxt] = True
            prev, cur = cur, nxt
        ids = np.array(walk, dtype=np.int64)
        directed_fwd = bool(np.all(out_deg[ids[:-1]] == 1) and np.all(in_deg[ids[1:]] == 1))
        directed_bwd = bool(np.all(in_deg[ids[:-1]] == 1) and np.all(out_deg[ids[1:]] == 1))
        if directed_bwd and not directed_fwd:
            ids = ids[::-1]
        elif not directed_fwd and ids[-1] < ids[0]:
            ids = ids[::-1]
        fe = first_edge[ids]
        chains.append((int(fe[fe >= 0].min()), ids))
    left = np.nonzero((deg > 0) & ~visited)[0]
    if left.size:
        raise StrandFormatError(f"{where}: the segments through vertex {int(left[0])} form a closed loop, not a strand")
    chains.sort(key=lambda c: c[0])
    return chains


def strands_from_index_lists(points: np.ndarray, chains: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Pack chains of vertex indices into (points (P, 3) float32, counts (N,) int64)."""
    if not chains:
        return np.zeros((0, 3), np.float32), np.zeros(0, np.int64)
    idx = np.concatenate(chains)
    return np.asarray(points, np.float32)[idx], np.array([len(c) for c in chains], dtype=np.int64)
