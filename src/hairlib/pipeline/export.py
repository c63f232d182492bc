"""Entry function of rule ``export_strands``: the strands a user opens, trimmed at the bust, in the
formats the config asks for (``.hair``, ``.ply``, ``.obj``, ``.usdc``, and ``.abc`` through bpy)."""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .common import atomic_output_dir

log = logging.getLogger("hairlib")
FORMATS = ("hair", "ply", "obj", "usdc", "abc")


def root_uvs(roots: np.ndarray, scalp_uv_npz: str | Path) -> np.ndarray:
    """(N, 2) scalp UV of each root: the UV of the nearest scalp vertex (head fit's ``scalp_uv.npz``,
    keys ``vertices`` (V, 3) metres and ``uv`` (V, 2))."""
    from scipy.spatial import cKDTree

    with np.load(scalp_uv_npz) as z:
        if "vertices" not in z.files or "uv" not in z.files:
            raise ValueError(f"{scalp_uv_npz}: needs keys 'vertices' and 'uv' (has {z.files})")
        v, uv = np.asarray(z["vertices"], np.float64), np.asarray(z["uv"], np.float32)
    return uv[cKDTree(v).query(np.asarray(roots, np.float64))[1]]


def export_strands(strands_path: str | Path, out_dir: str | Path, formats: Sequence[str], *,
                   bust_sdf: str | Path | None = None, tolerance_mm: float = 1.0, min_points: int = 2,
                   scalp_uv: str | Path | None = None, bpy_venv: str | Path = ".venv-bpy") -> dict:
    """Rule ``export_strands``: ``out_dir/strands.<fmt>`` for each format, plus ``clean.json``.

    Args:
        strands_path: Stage II's strands (world frame, metres).
        formats: subset of :data:`FORMATS`; ``abc`` needs the bpy venv (``make bpy-venv``).
        bust_sdf: Stage I's ``bust_sdf.npz``; None skips the trimming (reported in clean.json).
        tolerance_mm: depth inside the bust allowed before a strand is cut.
        scalp_uv: the head fit's ``scalp_uv.npz`` for the Alembic ``groom_root_uv``.
    Returns:
        The contents of clean.json (trim report, formats, counts).
    """
    from ..export.clean import sdf_from_grid, trim_inside
    from ..io.strands import read_strands, write_strands

    bad = sorted(set(formats) - set(FORMATS))
    if bad or not formats:
        raise ValueError(f"config key 'export.formats': {list(formats)} (choose from {list(FORMATS)})")
    strands = read_strands(strands_path)
    info: dict = {"source": str(strands_path), "formats": list(formats), "tolerance_mm": tolerance_mm}
    if bust_sdf is not None:
        strands, rep = trim_inside(strands, sdf_from_grid(bust_sdf), tolerance_mm / 1000.0, min_points)
        info["clean"] = rep.as_dict()
        log.info("clean export: %s", rep.as_dict())
    else:
        info["clean"] = None
    with atomic_output_dir(out_dir) as tmp:
        for fmt in formats:
            if fmt == "abc":
                from ..export.blender import write_alembic

                uv = root_uvs(strands.roots, scalp_uv) if scalp_uv else None
                info["abc"] = write_alembic(tmp / "strands.abc", strands, venv=bpy_venv, root_uv=uv)
            else:
                write_strands(tmp / f"strands.{fmt}", strands)
        info["strands"], info["points"] = strands.num_strands, int(strands.counts.sum())
        (tmp / "clean.json").write_text(json.dumps(info, indent=2) + "\n")
    return info
