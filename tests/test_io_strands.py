"""Tests of hairlib.io.strands: every strand file format, against independent spec writers."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from hairlib.io.strands import (
    SUPPORTED_EXTENSIONS, StrandFormatError, describe_strands, read_ply_strands, read_strands,
    write_ply_vertex_only, write_strands,
)
from hairlib.io.strandset import StrandSet

ATTR_FORMATS = {".hair", ".npz", ".usd", ".usda", ".usdc"}  # formats that store thickness/transparency/colour


def _hairstyle(seed: int = 0) -> StrandSet:
    """Variable-length strands (1, 2, 3, ... points) with all attributes, metres."""
    rng = np.random.default_rng(seed)
    counts = np.array([3, 1, 7, 2, 5, 12])
    p = int(counts.sum())
    return StrandSet(
        (rng.normal(size=(p, 3)) * 0.1).astype(np.float32), counts,
        thickness=rng.uniform(5e-5, 1e-4, p), transparency=rng.uniform(0, 1, p),
        colors=rng.uniform(0, 1, (p, 3)), info="test hairstyle",
    )


def _hair_bytes(counts, pts, flags, *, dseg=0, dthick=1.0, dtrans=0.0, dcol=(0, 0, 0), thick=None, trans=None,
                cols=None, sig=b"HAIR", npoints=None) -> bytes:
    """A .hair file straight from Cem Yuksel's spec (independent of hairlib's writer)."""
    out = struct.pack("<4sIIIIff3f88s", sig, len(counts), len(pts) if npoints is None else npoints, flags, dseg,
                      dthick, dtrans, *dcol, b"made by the test")
    if flags & 1:
        out += struct.pack(f"<{len(counts)}H", *[c - 1 for c in counts])
    out += struct.pack(f"<{3 * len(pts)}f", *np.ravel(pts))
    for bit, arr in ((4, thick), (8, trans), (16, cols)):
        if flags & bit:
            out += struct.pack(f"<{np.size(arr)}f", *np.ravel(arr))
    return out


def _data_bytes(strands: list[np.ndarray]) -> bytes:
    out = struct.pack("<i", len(strands))
    for s in strands:
        out += struct.pack("<i", len(s)) + struct.pack(f"<{3 * len(s)}f", *np.ravel(s))
    return out


@pytest.mark.parametrize("ext", SUPPORTED_EXTENSIONS)
def test_round_trip_every_format(tmp_path: Path, ext: str) -> None:
    s = _hairstyle()
    f = write_strands(tmp_path / f"style{ext}", s)
    assert f == tmp_path / f"style{ext}" and f.stat().st_size > 0
    r = read_strands(f)
    np.testing.assert_array_equal(r.counts, s.counts)
    np.testing.assert_array_equal(r.points, s.points)
    if ext in ATTR_FORMATS:
        np.testing.assert_allclose(r.thickness, s.thickness, rtol=1e-6)
        np.testing.assert_allclose(r.transparency, s.transparency, atol=1e-6)
        np.testing.assert_allclose(r.colors, s.colors, rtol=1e-6)
        assert r.info == s.info


@pytest.mark.parametrize("ext", [".npz", ".usda", ".hair"])
def test_round_trip_without_attributes(tmp_path: Path, ext: str) -> None:
    s = StrandSet(_hairstyle().points, _hairstyle().counts)
    r = read_strands(write_strands(tmp_path / f"bare{ext}", s))
    np.testing.assert_array_equal(r.points, s.points)
    if ext == ".hair":  # the format always defines thickness etc.: the header defaults come back
        assert r.thickness is not None and np.all(r.thickness == r.thickness[0])
    else:
        assert r.thickness is None and r.colors is None and r.transparency is None


def test_round_trip_empty(tmp_path: Path) -> None:
    empty = StrandSet.from_list([])
    for ext in (".hair", ".data", ".ply", ".npz", ".obj", ".usdc"):
        assert read_strands(write_strands(tmp_path / f"e{ext}", empty)).num_strands == 0


def test_read_independent_hair_file(tmp_path: Path) -> None:
    counts = [2, 1, 4]
    pts = np.arange(21, dtype=np.float32).reshape(7, 3) / 10
    thick = np.linspace(1, 2, 7, dtype=np.float32)
    cols = np.linspace(0, 1, 21, dtype=np.float32).reshape(7, 3)
    f = tmp_path / "indep.hair"
    f.write_bytes(_hair_bytes(counts, pts, 1 | 2 | 4 | 16, dtrans=0.25, thick=thick, cols=cols))
    r = read_strands(f)
    assert r.counts.tolist() == counts and r.info == "made by the test"
    np.testing.assert_array_equal(r.points, pts)
    np.testing.assert_array_equal(r.thickness, thick)
    np.testing.assert_array_equal(r.colors, cols)
    np.testing.assert_array_equal(r.transparency, np.full(7, 0.25, np.float32))  # absent: the default


def test_hair_defaults_when_arrays_absent(tmp_path: Path) -> None:
    pts = np.random.default_rng(4).random((3 * 4, 3)).astype(np.float32)
    f = tmp_path / "defaults.hair"
    f.write_bytes(_hair_bytes([4, 4, 4], pts, 2, dseg=3, dthick=0.5, dtrans=0.75, dcol=(0.1, 0.2, 0.3)))
    r = read_strands(f)
    assert r.counts.tolist() == [4, 4, 4]
    np.testing.assert_array_equal(r.points, pts)
    np.testing.assert_array_equal(r.thickness, np.full(12, 0.5, np.float32))
    np.testing.assert_array_equal(r.transparency, np.full(12, 0.75, np.float32))
    np.testing.assert_allclose(r.colors, np.tile([0.1, 0.2, 0.3], (12, 1)), rtol=1e-6)


def test_hair_writer_header(tmp_path: Path) -> None:
    uni = StrandSet.from_array(np.zeros((3, 5, 3)))
    raw = write_strands(tmp_path / "u.hair", uni).read_bytes()
    sig, n, p, flags, dseg = struct.unpack("<4sIIII", raw[:20])
    assert (sig, n, p, flags, dseg) == (b"HAIR", 3, 15, 2, 4) and len(raw) == 128 + 15 * 12
    raw = write_strands(tmp_path / "v.hair", _hairstyle()).read_bytes()
    flags = struct.unpack("<I", raw[12:16])[0]
    assert flags == 1 | 2 | 4 | 8 | 16
    assert list(struct.unpack("<6H", raw[128:140])) == [2, 0, 6, 1, 4, 11]


def test_hair_too_long_strand_rejected(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="65536"):
        write_strands(tmp_path / "long.hair", StrandSet(np.zeros((65537, 3)), [65537]))
    write_strands(tmp_path / "ok.hair", StrandSet(np.zeros((65536, 3)), [65536]))  # the limit itself fits


def test_hair_truncated_and_bad_files(tmp_path: Path) -> None:
    counts, pts = [2, 3], np.ones((5, 3), np.float32)
    good = _hair_bytes(counts, pts, 1 | 2 | 4, thick=np.ones(5))
    f = tmp_path / "cut.hair"
    f.write_bytes(good[: 128 + 4 + 30])  # inside the points array, which starts at 128 + 2 * 2
    with pytest.raises(StrandFormatError, match=r"cut\.hair.*byte offset 132\b"):
        read_strands(f)
    f.write_bytes(good[:-1])  # inside the thickness array at 132 + 60
    with pytest.raises(StrandFormatError, match=r"cut\.hair.*byte offset 192\b"):
        read_strands(f)
    f.write_bytes(good[:100])
    with pytest.raises(StrandFormatError, match=r"cut\.hair.*byte offset 0\b.*header"):
        read_strands(f)
    f.write_bytes(_hair_bytes(counts, pts, 1 | 2, sig=b"HAIX"))
    with pytest.raises(StrandFormatError, match=r"cut\.hair.*signature.*byte offset 0"):
        read_strands(f)
    f.write_bytes(_hair_bytes(counts, pts, 1 | 2, npoints=6))
    with pytest.raises(StrandFormatError, match=r"cut\.hair.*byte offset 128.*5 points.*says 6"):
        read_strands(f)


def test_read_independent_usc_data_and_truncation(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    strands = [rng.random((2, 3)).astype(np.float32), rng.random((1, 3)).astype(np.float32),
               rng.random((4, 3)).astype(np.float32)]
    raw = _data_bytes(strands)  # offsets: count0 @4, pts0 @8, count1 @32, pts1 @36, count2 @48, pts2 @52, end 100
    f = tmp_path / "salon.data"
    f.write_bytes(raw)
    r = read_strands(f)
    assert r.counts.tolist() == [2, 1, 4]
    np.testing.assert_array_equal(r.points, np.concatenate(strands))
    for cut, offset in ((70, 52), (50, 48), (2, 0), (40, 36)):
        f.write_bytes(raw[:cut])
        with pytest.raises(StrandFormatError, match=rf"salon\.data.*byte offset {offset}\b"):
            read_strands(f)
    f.write_bytes(raw + b"\0\0")
    with pytest.raises(StrandFormatError, match=r"trailing.*byte offset 100\b"):
        read_strands(f)


def _ply_header(fmt: str, nv: int, extra: list[str] = ()) -> bytes:
    lines = ["ply", f"format {fmt} 1.0", "comment written by the test", f"element vertex {nv}",
             "property float x", "property float y", "comment inside the header", "property float z", *extra,
             "end_header"]
    return ("\n".join(lines) + "\n").encode("ascii")


def test_read_independent_vertex_only_ply(tmp_path: Path) -> None:
    pts = np.random.default_rng(6).random((300, 3)).astype(np.float32)
    f = tmp_path / "nh.ply"
    f.write_bytes(_ply_header("binary_little_endian", 300) + struct.pack("<900f", *pts.ravel()))
    r = read_strands(f)
    assert r.counts.tolist() == [100, 100, 100]
    np.testing.assert_array_equal(r.points, pts)
    r = read_ply_strands(f, points_per_strand=30)
    assert r.num_strands == 10 and r.is_uniform
    with pytest.raises(StrandFormatError, match=r"nh\.ply.*300 vertices.*7 points"):
        read_ply_strands(f, points_per_strand=7)
    f.write_bytes(_ply_header("binary_little_endian", 300) + struct.pack("<899f", *pts.ravel()[:-1]))
    with pytest.raises(StrandFormatError, match=r"nh\.ply.*truncated at byte offset \d+"):
        read_strands(f)
    body = "".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in pts.astype(float).tolist())
    f.write_bytes(_ply_header("ascii", 300) + body.encode())
    np.testing.assert_array_equal(read_strands(f).points, pts)
    f.write_bytes(_ply_header("binary_big_endian", 300) + pts.astype(">f4").tobytes())
    with pytest.raises(StrandFormatError, match="big_endian"):
        read_strands(f)


def test_ply_edges_chains_from_independent_file(tmp_path: Path) -> None:
    # ascii, strands listed in shuffled edge order, one strand's edges reversed, one lone vertex
    pts = np.arange(24, dtype=float).reshape(8, 3)
    edges = [(5, 6), (1, 2), (0, 1), (6, 7), (4, 5)]  # strands 0->1->2, 4->5->6->7, lone vertex 3
    hdr = _ply_header("ascii", 8, ["element edge 5", "property int vertex1", "property int vertex2"])
    body = "".join(" ".join(map(str, p)) + "\n" for p in pts.tolist()) + "".join(f"{a} {b}\n" for a, b in edges)
    f = tmp_path / "edges.ply"
    f.write_bytes(hdr + body.encode())
    r = read_strands(f)
    assert r.counts.tolist() == [3, 1, 4]
    np.testing.assert_array_equal(r.points, pts[[0, 1, 2, 3, 4, 5, 6, 7]].astype(np.float32))
    # reversed direction on every edge of a chain: the root is the source, vertex 7
    f.write_bytes(hdr.replace(b"edge 5", b"edge 3") + (body.split("5 6\n")[0] + "7 6\n6 5\n5 4\n").encode())
    r = read_strands(f)
    assert r.counts.tolist() == [1, 1, 1, 1, 4] and r.strand(4)[0].tolist() == [21, 22, 23]
    f.write_bytes(hdr + body.replace("6 7\n", "5 7\n").encode())  # vertex 5 in three edges
    with pytest.raises(StrandFormatError, match=r"edges\.ply.*vertex 5.*3 segments"):
        read_strands(f)


def test_ply_writers(tmp_path: Path) -> None:
    s = _hairstyle()
    raw = write_strands(tmp_path / "w.ply", s).read_bytes()
    head = raw[: raw.index(b"end_header\n") + 11].decode()
    assert "binary_little_endian" in head and "element edge 24" in head and "property int vertex1" in head
    assert f"element vertex {len(s.points)}" in head
    with pytest.raises(ValueError, match="same number of points"):
        write_ply_vertex_only(tmp_path / "nh.ply", s)
    uni = StrandSet.from_array(np.random.default_rng(7).random((3, 100, 3)))
    r = read_strands(write_ply_vertex_only(tmp_path / "nh.ply", uni))
    assert "element edge" not in (tmp_path / "nh.ply").read_bytes()[:400].decode(errors="replace")
    np.testing.assert_array_equal(r.as_array(), uni.as_array())


def test_obj_two_index_segments_and_polylines(tmp_path: Path) -> None:
    text = "\n".join([
        "# mixed OBJ", "o hair",
        "v 0 0 0", "v 0 0 1", "v 0 0 2", "v 1 0 0", "v 1 0 1", "v 1 0 2", "v 1 0 3", "v 2 0 0", "v 5 5 5",
        "l 4 5", "l 6 7", "l 5 6",  # one strand 4-5-6-7 given as shuffled 2-index segments
        "l 1 2 3",  # a polyline
        "l 8/1 -1/2",  # a 2-point strand with v/vt indices and a negative index
        "p 9",
    ]) + "\n"
    f = tmp_path / "mixed.obj"
    f.write_text(text)
    r = read_strands(f)
    assert r.counts.tolist() == [4, 3, 2, 1]
    np.testing.assert_array_equal(r.strand(0)[:, 2], [0, 1, 2, 3])
    np.testing.assert_array_equal(r.strand(0)[:, 0], [1, 1, 1, 1])
    np.testing.assert_array_equal(r.strand(2), [[2, 0, 0], [5, 5, 5]])
    f.write_text("v 0 0 0\nv 1 1 1\nl 1 3\n")
    with pytest.raises(StrandFormatError, match=r"mixed\.obj: line 3.*index 3"):
        read_strands(f)
    f.write_text("v 0 0 0\nv 1 x 1\n")
    with pytest.raises(StrandFormatError, match=r"mixed\.obj: line 2"):
        read_strands(f)


def test_usd_read_back_with_pxr(tmp_path: Path) -> None:
    from pxr import Usd, UsdGeom

    s = _hairstyle()
    for ext in (".usda", ".usdc"):
        f = write_strands(tmp_path / f"hair{ext}", s)
        stage = Usd.Stage.Open(str(f))
        curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/Hair/Strands"))
        assert curves and curves.GetTypeAttr().Get() == UsdGeom.Tokens.linear
        assert list(curves.GetCurveVertexCountsAttr().Get()) == s.counts.tolist()
        np.testing.assert_array_equal(np.asarray(curves.GetPointsAttr().Get()), s.points)
        assert curves.GetWidthsInterpolation() == UsdGeom.Tokens.vertex
        np.testing.assert_allclose(np.asarray(curves.GetWidthsAttr().Get()), s.thickness, rtol=1e-6)
        assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert (tmp_path / "hair.usda").read_bytes().startswith(b"#usda")
    assert (tmp_path / "hair.usdc").read_bytes().startswith(b"PXR-USDC")
    bare = write_strands(tmp_path / "bare.usd", StrandSet(s.points, s.counts))
    stage = Usd.Stage.Open(str(bare))
    widths = UsdGeom.BasisCurves(stage.GetPrimAtPath("/Hair/Strands")).GetWidthsAttr().Get()
    np.testing.assert_allclose(np.asarray(widths), 1e-4, rtol=1e-6)
    assert len(widths) == len(s.points)


def test_fmt_override_and_unknown_extension(tmp_path: Path) -> None:
    s = _hairstyle()
    f = write_strands(tmp_path / "style.bin", s, fmt="npz")
    assert f.exists() and not (tmp_path / "style.bin.npz").exists()
    (tmp_path / "style.bin").rename(tmp_path / "style.npz")
    np.testing.assert_array_equal(read_strands(tmp_path / "style.npz").points, s.points)
    assert write_strands(tmp_path / "a.usd", s, fmt="usda").read_bytes().startswith(b"#usda")
    for call in (lambda: read_strands(tmp_path / "x.abc"), lambda: write_strands(tmp_path / "x.abc", s)):
        with pytest.raises(ValueError, match=r"x\.abc.*'\.abc'.*\.hair.*\.data.*\.ply.*\.npz.*\.obj.*\.usda"):
            call()
    with pytest.raises(ValueError, match="supported"):
        write_strands(tmp_path / "x.hair", s, fmt="fbx")


def test_npz_variants(tmp_path: Path) -> None:
    arr = np.random.default_rng(8).random((4, 6, 3)).astype(np.float32)
    np.savez(tmp_path / "arr.npz", strands=arr)
    np.testing.assert_array_equal(read_strands(tmp_path / "arr.npz").as_array(), arr)
    np.savez(tmp_path / "bad.npz", points=arr.reshape(-1, 3))
    with pytest.raises(StrandFormatError, match=r"bad\.npz.*'counts'"):
        read_strands(tmp_path / "bad.npz")
    np.savez(tmp_path / "bad.npz", points=arr.reshape(-1, 3), counts=np.array([6, 6]))
    with pytest.raises(StrandFormatError, match=r"bad\.npz.*counts sum"):
        read_strands(tmp_path / "bad.npz")


def test_describe_strands_known_answer() -> None:
    # a 10 mm straight strand (3 points), a 20 mm L-shaped one (3 points), a 1-point strand
    pts = np.array([[0, 0, 0], [0, 0, 0.005], [0, 0, 0.01],
                    [0.1, 0, 0], [0.11, 0, 0], [0.11, 0.01, 0], [-0.05, 0.2, 0.3]], np.float32)
    d = describe_strands(StrandSet(pts, [3, 3, 1], thickness=np.full(7, 8e-5)))
    assert d["num_strands"] == 3 and d["num_points"] == 7
    assert (d["points_per_strand_min"], d["points_per_strand_median"], d["points_per_strand_max"]) == (1, 3, 3)
    assert d["strand_length_mm_min"] == pytest.approx(0.0)
    assert d["strand_length_mm_median"] == pytest.approx(10.0, rel=1e-5)
    assert d["strand_length_mm_max"] == pytest.approx(20.0, rel=1e-5)
    np.testing.assert_allclose(d["bbox_min_m"], [-0.05, 0, 0], atol=1e-7)
    np.testing.assert_allclose(d["bbox_max_m"], [0.11, 0.2, 0.3], atol=1e-7)
    assert d["has_thickness"] and not d["has_colors"] and not d["has_transparency"]
    assert d["thickness_mm_median"] == pytest.approx(0.08, rel=1e-5)
    assert describe_strands(StrandSet.from_list([]))["bbox_min_m"] is None


def test_ply_mesh_with_faces_rejected(tmp_path: Path) -> None:
    pts = np.eye(3, dtype=np.float32)
    hdr = _ply_header("binary_little_endian", 3, ["element face 1", "property list uchar int vertex_indices"])
    f = tmp_path / "mesh.ply"
    f.write_bytes(hdr + pts.tobytes() + struct.pack("<B3i", 3, 0, 1, 2))
    with pytest.raises(StrandFormatError, match=r"mesh\.ply.*1 faces"):
        read_strands(f)
    f.write_bytes(hdr + pts.tobytes() + struct.pack("<B2i", 3, 0, 1))  # the list is cut short
    with pytest.raises(StrandFormatError, match=rf"mesh\.ply.*truncated at byte offset {len(hdr) + 36 + 1}\b"):
        read_strands(f)


def test_usd_foreign_stage_units_and_transform(tmp_path: Path) -> None:
    from pxr import Gf, Usd, UsdGeom

    f = tmp_path / "cm.usda"
    stage = Usd.Stage.CreateNew(str(f))
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)  # centimetres
    xf = UsdGeom.Xform.Define(stage, "/Groom")
    xf.AddTranslateOp().Set(Gf.Vec3d(100.0, 0.0, 0.0))
    c = UsdGeom.BasisCurves.Define(stage, "/Groom/Curves")
    c.CreateTypeAttr(UsdGeom.Tokens.linear)
    c.CreateCurveVertexCountsAttr([2, 3])
    c.CreatePointsAttr([(0, 0, 0), (0, 10, 0), (1, 0, 0), (1, 5, 0), (1, 10, 0)])
    c.CreateWidthsAttr([0.01])
    c.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    stage.GetRootLayer().Save()
    del stage
    r = read_strands(f)
    assert r.counts.tolist() == [2, 3]
    np.testing.assert_allclose(r.points[[0, 1, 4]], [[1, 0, 0], [1, 0.1, 0], [1.01, 0.1, 0]], atol=1e-6)
    np.testing.assert_allclose(r.thickness, np.full(5, 1e-4), rtol=1e-5)
