"""Alembic curves for Unreal's groom importer, written through Blender's Python module ``bpy`` 4.5
in its own venv (``make bpy-venv`` -> ``.venv-bpy``), and read-back of any export through ``bpy``.

What the ``.abc`` holds (``bpy_worker.py`` builds one hair-curves object, ``wm.alembic_export``):

* one ``ICurves`` (linear polylines, first point = root), y up, in centimetres (``scale`` 100 from
  metres: Unreal's groom importer takes one unit as 1 cm with its default conversion);
* widths per vertex (Alembic's standard ``width``, kVertexScope) = strand diameter (``.hair`` thickness,
  or ``default_width``), which Unreal converts into ``groom_width`` (the spec's "Width" section);
* the groom schema's general attributes ``groom_version_major`` = 1, ``groom_version_minor`` = 5,
  ``groom_tool``, and per curve ``groom_id`` (0..N-1) and ``groom_root_uv`` (the root's scalp UV,
  when given), as Alembic **user properties** (``.userProperties`` of the curves schema).

Limit, said plainly: Blender 4.5's Alembic writer exports no generic curve attributes (arbGeomParams),
which is where Unreal's importer reads per-curve ``groom_*`` attributes; the groom attributes above go
out as user properties instead. Unreal imports the curves and widths either way (the spec: a file that
does not follow the schema still imports, "without any custom attributes"); whether it reads the user
properties could not be checked here (no Unreal Engine on this machine).
"""

from __future__ import annotations

import json
import logging
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from hairlib.io.strandset import StrandSet

log = logging.getLogger("hairlib")
_WHERE = "hairlib.export.blender"
WORKER = Path(__file__).with_name("bpy_worker.py")
GROOM_VERSION = (1, 5)
DEFAULT_VENV = ".venv-bpy"


def bpy_python(venv: str | Path = DEFAULT_VENV) -> Path:
    """The interpreter of the bpy venv. Raises ValueError naming it and the make target when missing."""
    py = Path(venv) / "bin" / "python"
    if not py.is_file():
        raise ValueError(f"{py}: the bpy venv is missing; `make bpy-venv` builds it (bpy==4.5.15, Python 3.11), "
                         f"or point config key 'export.bpy_venv' at one")
    return py


def have_bpy(venv: str | Path = DEFAULT_VENV) -> str | None:
    """None when the bpy venv imports bpy, else the reason it cannot be used."""
    try:
        py = bpy_python(venv)
    except ValueError as e:
        return str(e)
    p = subprocess.run([str(py), "-c", "import bpy"], capture_output=True, text=True, timeout=300)
    return None if p.returncode == 0 else f"{py}: `import bpy` failed: {p.stderr.strip()[-300:]}"


def _call(request: dict, venv: str | Path, timeout: float = 1800) -> dict:
    py = bpy_python(venv)
    with tempfile.TemporaryDirectory(prefix="hairlib-bpy-") as tmp:
        req, resp = Path(tmp) / "request.json", Path(tmp) / "response.json"
        req.write_text(json.dumps(request))
        p = subprocess.run([str(py), str(WORKER), str(req), str(resp)], capture_output=True, text=True, timeout=timeout)
        if not resp.is_file():
            raise RuntimeError(f"{_WHERE}: the bpy worker died (exit {p.returncode}): {p.stderr.strip()[-2000:]}")
        out = json.loads(resp.read_text())
    if "error" in out:
        raise RuntimeError(f"{_WHERE}: the bpy worker failed on {request.get('out') or request.get('path')}: {out['error']}")
    return out


def write_alembic(path: str | Path, strands: StrandSet, *, venv: str | Path = DEFAULT_VENV,
                  root_uv: np.ndarray | None = None, default_width: float = 8e-5, scale: float = 100.0,
                  tool: str = "hairlib") -> dict:
    """Write ``strands`` (metres, y up) as an Alembic groom (module docstring), atomically.

    Args:
        root_uv: optional (N, 2) scalp UV of each root.
        default_width: strand diameter (metres) where ``strands.thickness`` is absent (80 um).
        scale: file units per metre (100: centimetres, Unreal's default).
    Returns:
        The worker's counts: ``curves``, ``points``, ``bpy`` version.
    """
    path = Path(path)
    if strands.num_strands == 0:
        raise ValueError(f"{path}: no strands to export")
    if root_uv is not None and np.asarray(root_uv).shape != (strands.num_strands, 2):
        raise ValueError(f"{path}: root_uv must be ({strands.num_strands}, 2), got {np.asarray(root_uv).shape}")
    width = strands.thickness if strands.thickness is not None else np.full(len(strands.points), default_width, np.float32)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_abc = path.with_name(path.stem + ".tmp" + path.suffix)
    with tempfile.TemporaryDirectory(prefix="hairlib-abc-") as tmp:
        npz = Path(tmp) / "strands.npz"
        arrays = {"points": strands.points, "counts": strands.counts, "radius": (0.5 * np.asarray(width)).astype(np.float32)}
        if root_uv is not None:
            arrays["root_uv"] = np.asarray(root_uv, np.float32)
        np.savez(npz, **arrays)
        props = {"groom_version_major": GROOM_VERSION[0], "groom_version_minor": GROOM_VERSION[1], "groom_tool": tool}
        out = _call({"mode": "write_alembic", "npz": str(npz), "out": str(tmp_abc), "scale": float(scale),
                     "props": props}, venv)
    tmp_abc.replace(path)
    log.info("Alembic groom %s: %d curves, %d points (bpy %s)", path, out["curves"], out["points"], out.get("bpy"))
    return out


def read_back(path: str | Path, *, venv: str | Path = DEFAULT_VENV, positions: bool = False) -> list[dict]:
    """Import ``path`` (.abc, .usd*, .ply, .obj) through bpy and return per object its type and counts
    (``bpy_worker.py``'s ``read`` mode)."""
    return _call({"mode": "read", "path": str(Path(path).resolve()), "positions": positions}, venv)["objects"]
