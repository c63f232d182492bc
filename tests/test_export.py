"""Exports a user opens: strands trimmed at the bust (known answers on a sphere), and every written
format imported back through bpy (exact curve and point counts) where the bpy venv exists."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from hairlib.export.clean import sdf_from_mesh, trim_inside
from hairlib.io.strandset import StrandSet

REPO = Path(__file__).resolve().parents[1]
BPY_VENV = Path(os.environ.get("HAIRLIB_BPY_VENV", REPO / ".venv-bpy"))


def sphere_sdf(radius: float = 0.1):
    return lambda p: np.linalg.norm(np.asarray(p, np.float64), axis=1) - radius


def radial_strands() -> StrandSet:
    """Three strands of 11 points rooted on a 0.1 m sphere: outward (stays), inward from the
    root (dropped), outward then back through the sphere (trimmed where it enters)."""
    t = np.linspace(0.0, 1.0, 11)[:, None]
    x = np.array([1.0, 0.0, 0.0])
    out = (0.1 + 0.05 * t) * x
    inward = (0.1 - 0.05 * t) * np.array([0.0, 1.0, 0.0])
    # along z from 0.11 m out, then straight back in through the surface (points 0..5 out, 6.. in)
    r = np.concatenate([np.linspace(0.11, 0.13, 6), np.linspace(0.11, 0.03, 5)])
    back = r[:, None] * np.array([0.0, 0.0, 1.0])
    pts = np.concatenate([out, inward, back]).astype(np.float32)
    thick = np.linspace(1e-4, 2e-4, len(pts)).astype(np.float32)
    return StrandSet(pts, np.array([11, 11, 11]), thickness=thick)


def test_trim_inside_known_answers() -> None:
    s = radial_strands()
    clean, rep = trim_inside(s, sphere_sdf(), tolerance=0.001)
    # strand 1 is deeper than 1 mm from its second point (0.095 m): 1 point left -> dropped
    assert rep.strands_in == 3 and rep.strands_kept == 2 and rep.strands_dropped == 1
    # strand 2: points at r = 0.11..0.13 (6), then 0.11 (outside), 0.09 (first deep one): 7 kept
    assert clean.counts.tolist() == [11, 7] and rep.strands_trimmed == 1
    assert rep.points_kept == 18
    np.testing.assert_array_equal(clean.points[:11], s.points[:11])
    assert np.linalg.norm(clean.points, axis=1).min() >= 0.1 - 0.001 - 1e-7  # nothing deeper than the tolerance
    np.testing.assert_array_equal(clean.thickness[11:], s.thickness[22:29])  # attributes follow the points
    # a generous tolerance keeps the whole inward strand's first 2 points (0.1, 0.095 is 5 mm deep)
    clean2, rep2 = trim_inside(s, sphere_sdf(), tolerance=0.0051)
    assert clean2.counts.tolist()[:2] == [11, 2]
    with pytest.raises(ValueError, match="tolerance"):
        trim_inside(s, sphere_sdf(), tolerance=-1.0)


def test_trim_with_mesh_sdf_matches_exact_sphere() -> None:
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=5, radius=0.1)
    s = radial_strands()
    a, _ = trim_inside(s, sphere_sdf(), tolerance=0.002)
    b, _ = trim_inside(s, sdf_from_mesh(mesh), tolerance=0.002)
    assert a.counts.tolist() == b.counts.tolist()


def _grid_file(tmp_path: Path) -> Path:
    from hairlib.coarse.grids import save_grid

    n = 48
    ax = np.linspace(-0.2, 0.2, n)
    X, Y, Z = np.meshgrid(ax, ax, ax, indexing="ij")
    sdf = (np.sqrt(X**2 + Y**2 + Z**2) - 0.1).astype(np.float32)
    path = tmp_path / "bust_sdf.npz"
    save_grid(path, sdf, np.array([-0.2] * 3), np.array([0.2] * 3))
    return path


def test_export_entry_trims_with_the_grid(tmp_path: Path) -> None:
    from hairlib.io.strands import read_strands, write_strands
    from hairlib.pipeline.export import export_strands

    write_strands(tmp_path / "in.hair", radial_strands())
    info = export_strands(tmp_path / "in.hair", tmp_path / "out", ["hair", "ply", "obj", "usdc"],
                          bust_sdf=_grid_file(tmp_path), tolerance_mm=1.0)
    assert info["clean"]["strands_kept"] == 2 and info["strands"] == 2
    for fmt in ("hair", "ply", "obj", "usdc"):
        back = read_strands(tmp_path / "out" / f"strands.{fmt}")
        assert back.counts.tolist() == [11, 7], fmt
    with pytest.raises(ValueError, match="export.formats"):
        export_strands(tmp_path / "in.hair", tmp_path / "out2", ["fbx"])


def _bpy_reason() -> str | None:
    from hairlib.export.blender import have_bpy

    return have_bpy(BPY_VENV)


def test_every_format_reads_back_through_bpy(tmp_path: Path) -> None:
    reason = _bpy_reason()
    if reason:
        pytest.skip(f"bpy extra not built ({reason})")
    from hairlib.export.blender import read_back, write_alembic
    from hairlib.io.strands import write_strands

    rng = np.random.default_rng(0)
    counts = rng.integers(5, 30, size=200)
    roots = rng.normal(size=(200, 3))
    roots = 0.1 * roots / np.linalg.norm(roots, axis=1, keepdims=True)
    pts = np.concatenate([roots[i] + np.linspace(0, 0.05, c)[:, None] * roots[i] * 10 for i, c in enumerate(counts)])
    s = StrandSet(pts.astype(np.float32), counts)
    P, N = int(counts.sum()), len(counts)
    write_alembic(tmp_path / "s.abc", s, venv=BPY_VENV, root_uv=rng.random((N, 2)))
    for fmt in ("usdc", "usda", "ply", "obj"):
        write_strands(tmp_path / f"s.{fmt}", s)
    got = {}
    for fmt in ("abc", "usdc", "usda", "ply", "obj"):
        objs = read_back(tmp_path / f"s.{fmt}", venv=BPY_VENV, positions=(fmt == "abc"))
        got[fmt] = objs
        if fmt in ("abc", "usdc", "usda"):
            curves = [o for o in objs if o["type"] == "CURVES"]
            assert len(curves) == 1, (fmt, objs)
            assert curves[0]["curves"] == N and curves[0]["points"] == P, fmt
        else:
            meshes = [o for o in objs if o["type"] == "MESH"]
            assert len(meshes) == 1, (fmt, objs)
            assert meshes[0]["vertices"] == P and meshes[0]["edges"] == P - N, fmt
    abc = [o for o in got["abc"] if o["type"] == "CURVES"][0]
    # Blender's importer does not turn Alembic user properties back into custom properties: look in the file
    data = (tmp_path / "s.abc").read_bytes()
    for name in (b"groom_version_major", b"groom_version_minor", b"groom_tool", b"groom_id", b"groom_root_uv", b"width"):
        assert name in data, name
    # positions: written in cm, y up; Blender reads them back z up: (x, y, z) -> (x, -z, y)
    b = np.asarray(abc["positions"])
    expect = 100.0 * np.stack([pts[:, 0], -pts[:, 2], pts[:, 1]], axis=1)[: len(b)]
    np.testing.assert_allclose(b, expect, atol=1e-3)
    assert np.allclose(abc["matrix_scale"], 1.0)  # the centimetres are in the points, not in a transform
    assert abc["sizes"] == counts.tolist()[: len(abc["sizes"])]
