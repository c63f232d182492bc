"""The `hairlib` command line: convert, info, metrics, synth, and its error reporting."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hairlib.cli import main
from hairlib.io.strands import read_strands, write_strands
from hairlib.io.strandset import StrandSet


def _hairstyle(n: int = 50, l: int = 20, seed: int = 0) -> StrandSet:
    rng = np.random.default_rng(seed)
    roots = rng.normal(size=(n, 3))
    roots = 0.1 * roots / np.linalg.norm(roots, axis=1, keepdims=True)
    t = np.linspace(0, 0.15, l)[None, :, None]
    pts = roots[:, None, :] + t * (roots[:, None, :] / 0.1 + np.array([0, -1.0, 0]))
    return StrandSet.from_array(pts.astype(np.float32))


@pytest.mark.parametrize("ext", [".data", ".ply", ".obj", ".usda", ".npz"])
def test_convert_round_trip(tmp_path: Path, ext: str, capsys) -> None:
    src = tmp_path / "in.hair"
    write_strands(src, _hairstyle())
    assert main(["convert", str(src), str(tmp_path / f"out{ext}")]) == 0
    back = read_strands(tmp_path / f"out{ext}")
    np.testing.assert_allclose(back.points, read_strands(src).points, atol=1e-6)
    assert "50 strands" in capsys.readouterr().out


def test_convert_resamples(tmp_path: Path) -> None:
    write_strands(tmp_path / "a.hair", _hairstyle(l=7))
    assert main(["convert", str(tmp_path / "a.hair"), str(tmp_path / "b.npz"), "--points", "100"]) == 0
    assert set(read_strands(tmp_path / "b.npz").counts.tolist()) == {100}


def test_info_strands(tmp_path: Path, capsys) -> None:
    write_strands(tmp_path / "a.hair", _hairstyle(n=12))
    assert main(["info", str(tmp_path / "a.hair")]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["num_strands"] == 12


def test_metrics_prints_table_and_writes_csv(tmp_path: Path, capsys) -> None:
    # parallel vertical strands on a 1 cm grid: a 2.5 mm move brings no point near another strand
    gx, gz = np.meshgrid(np.arange(10) * 0.01, np.arange(10) * 0.01)
    y = np.linspace(0.0, -0.2, 100)
    pts = np.stack([np.broadcast_to(gx.reshape(-1, 1), (100, 100)), np.broadcast_to(y, (100, 100)),
                    np.broadcast_to(gz.reshape(-1, 1), (100, 100))], axis=-1)
    gt = StrandSet.from_array(pts.astype(np.float32))
    write_strands(tmp_path / "gt.hair", gt)
    moved = StrandSet(gt.points + np.float32([0.0025, 0, 0]), gt.counts)
    write_strands(tmp_path / "pred.hair", moved)
    assert main(["metrics", str(tmp_path / "pred.hair"), str(tmp_path / "gt.hair"), "--csv", str(tmp_path / "m.csv")]) == 0
    out = capsys.readouterr().out
    assert "2/20" in out and "Chamfer" in out
    df = pd.read_csv(tmp_path / "m.csv").set_index("d_mm")
    assert df.loc[2.0, "precision"] == pytest.approx(0.0, abs=1e-9)
    assert df.loc[3.0, "recall"] == pytest.approx(100.0)


def test_errors_are_reported_not_raised(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "broken.hair"
    bad.write_bytes(b"NOPE" + bytes(200))
    assert main(["info", str(bad)]) == 2
    assert "broken.hair" in capsys.readouterr().err
    assert main(["convert", str(bad), str(tmp_path / "x.xyz")]) == 2


def test_help_for_every_subcommand(capsys) -> None:
    for cmd in ("synth", "metrics", "convert", "info", "orient", "masks", "landmarks", "fit-head"):
        with pytest.raises(SystemExit) as e:
            main([cmd, "--help"])
        assert e.value.code == 0
        assert "usage: hairlib " + cmd in capsys.readouterr().out


def test_orient_writes_preview_and_npz(tmp_path: Path) -> None:
    import cv2

    from hairlib.preprocess.orientation import load_orientation

    yy, xx = np.mgrid[0:64, 0:80]
    img = (127 + 100 * np.sin(2 * np.pi * 0.23 * xx)).astype(np.uint8)  # vertical stripes
    cv2.imwrite(str(tmp_path / "g.png"), img)
    assert main(["orient", str(tmp_path / "g.png"), str(tmp_path / "o.png")]) == 0
    assert cv2.imread(str(tmp_path / "o.png")).shape == (64, 80, 3)
    assert main(["orient", str(tmp_path / "g.png"), str(tmp_path / "o.npz")]) == 0
    omap = load_orientation(tmp_path / "o.npz")
    inner = omap.angle[16:48, 16:64]
    err = np.minimum(inner, np.pi - inner)  # vertical lines: angle 0 (mod pi) in the shared convention
    assert np.median(err) < np.deg2rad(3)
