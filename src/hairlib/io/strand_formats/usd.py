"""USD ``BasisCurves`` strands via pxr (usd-core): ``.usda`` ASCII, ``.usd``/``.usdc`` crate.

Written layout: stage upAxis Y, metersPerUnit 1, default prim ``/Hair`` (Xform) holding
``/Hair/Strands`` (BasisCurves, type linear, wrap nonperiodic) with ``curveVertexCounts``,
``points``, ``widths`` (thickness if present, else a constant 1e-4 m, vertex interpolation),
``primvars:displayColor`` (colours) and ``primvars:displayOpacity`` (1 - transparency).
1-point strands are stored as 1-vertex curves (renderers skip them; hairlib reads them back).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from hairlib.io.strandset import StrandSet

from ._common import StrandFormatError

DEFAULT_WIDTH_M = 1e-4
_DEFAULT_WIDTH_KEY = "hairlib:defaultWidth"  # customData flag: widths are the default, not thickness


def write_usd(path: str | Path, strands: StrandSet, *, encoding: str | None = None) -> Path:
    """Write ``strands`` as one linear BasisCurves prim.

    Args:
        path: .usd, .usda or .usdc (another suffix needs ``encoding``).
        encoding: "usda" (ASCII) or "usdc" (crate); default from the suffix (.usd -> crate).
    """
    from pxr import Usd, UsdGeom, Vt

    path = Path(path)
    ext = path.suffix.lower().lstrip(".")
    encoding = encoding or ("usda" if ext == "usda" else "usdc")
    if encoding not in ("usda", "usdc"):
        raise ValueError(f"{path}: USD encoding must be 'usda' or 'usdc', got {encoding!r}")
    if ext in ("usda", "usdc") and ext != encoding:
        raise ValueError(f"{path}: suffix .{ext} contradicts the requested USD encoding {encoding!r}")
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    root = UsdGeom.Xform.Define(stage, "/Hair")
    stage.SetDefaultPrim(root.GetPrim())
    curves = UsdGeom.BasisCurves.Define(stage, "/Hair/Strands")
    curves.CreateTypeAttr(UsdGeom.Tokens.linear)
    curves.CreateWrapAttr(UsdGeom.Tokens.nonperiodic)
    curves.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(strands.counts.astype(np.int32)))
    pts = Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(strands.points, np.float32))
    curves.CreatePointsAttr(pts)
    default_width = strands.thickness is None
    w = np.full(len(strands.points), DEFAULT_WIDTH_M, np.float32) if default_width else strands.thickness
    widths = Vt.FloatArray.FromNumpy(np.ascontiguousarray(w, np.float32))
    wattr = curves.CreateWidthsAttr(widths)
    curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    if default_width:
        wattr.SetCustomDataByKey(_DEFAULT_WIDTH_KEY, True)
    if len(strands.points):
        curves.CreateExtentAttr(UsdGeom.Curves.ComputeExtent(pts, widths))
    if strands.colors is not None:
        pv = curves.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex)
        pv.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(strands.colors, np.float32)))
    if strands.transparency is not None:
        pv = curves.CreateDisplayOpacityPrimvar(UsdGeom.Tokens.vertex)
        pv.Set(Vt.FloatArray.FromNumpy(np.ascontiguousarray(1.0 - strands.transparency, np.float32)))
    layer = stage.GetRootLayer()
    if strands.info:
        layer.documentation = strands.info
    if ext in ("usd", encoding):
        args = {"format": encoding} if ext == "usd" else {}
        if not layer.Export(str(path), "", args):
            raise OSError(f"{path}: USD export failed")
        return path
    fd, tmp = tempfile.mkstemp(suffix="." + encoding, dir=path.parent)
    os.close(fd)
    try:
        if not layer.Export(tmp):
            raise OSError(f"{path}: USD export failed")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def _per_point(values: np.ndarray, interp: str, counts: np.ndarray, what: str) -> np.ndarray:
    """Broadcast a constant / uniform (per-curve) / vertex / varying array to one row per point."""
    p = int(counts.sum())
    if interp == "constant" and len(values) >= 1:
        return np.repeat(values[:1], p, 0)
    if interp == "uniform" and len(values) == len(counts):
        return np.repeat(values, counts, 0)
    if interp in ("vertex", "varying") and len(values) == p:
        return values
    raise StrandFormatError(f"{what}: {len(values)} values with interpolation '{interp}' for {len(counts)} curves / {p} points")


def read_usd(path: str | Path) -> StrandSet:
    """Read every BasisCurves prim of a USD stage into one StrandSet, in metres, world frame.

    Points are transformed to world by each prim's local-to-world transform and scaled by
    the stage's metersPerUnit (USD's fallback when unauthored is 0.01, centimetres); no
    up-axis rotation is applied. Widths become thickness (unless they are hairlib's default),
    displayColor becomes colors, 1 - displayOpacity becomes transparency; an attribute is
    kept only if every curve prim has it. Curve points are returned as authored, whatever
    the basis (linear, bezier, ...).

    Raises:
        StrandFormatError: unreadable stage, no BasisCurves prim, or array sizes that disagree
            (the message names the prim).
    """
    from pxr import Tf, Usd, UsdGeom

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    try:
        stage = Usd.Stage.Open(str(path))
    except Tf.ErrorException as exc:
        raise StrandFormatError(f"{path}: not a readable USD stage ({str(exc).strip()[:300]})") from None
    if stage is None:
        raise StrandFormatError(f"{path}: not a readable USD stage")
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    time = Usd.TimeCode.Default()
    parts: dict[str, list] = {"points": [], "counts": [], "thickness": [], "colors": [], "transparency": []}
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.BasisCurves):
            continue
        where = f"{path}: prim <{prim.GetPath()}>"
        c = UsdGeom.BasisCurves(prim)
        counts = np.asarray(c.GetCurveVertexCountsAttr().Get(time) or [], dtype=np.int64)
        pts = np.asarray(c.GetPointsAttr().Get(time) or [], dtype=np.float64).reshape(-1, 3)
        if int(counts.sum()) != len(pts) or (counts.size and counts.min() < 1):
            raise StrandFormatError(f"{where}: curveVertexCounts sum to {int(counts.sum())} (min {counts.min(initial=0)}) "
                                    f"but points has {len(pts)} entries")
        m = np.asarray(c.ComputeLocalToWorldTransform(time), dtype=np.float64)  # row-vector convention
        pts = pts @ m[:3, :3] + m[3, :3]
        scale = abs(np.linalg.det(m[:3, :3])) ** (1.0 / 3.0) * mpu
        parts["points"].append(pts * mpu)
        parts["counts"].append(counts)
        wattr = c.GetWidthsAttr()
        w = wattr.Get(time)
        if w is not None and len(w) and not wattr.GetCustomDataByKey(_DEFAULT_WIDTH_KEY):
            parts["thickness"].append(_per_point(np.asarray(w, np.float64), c.GetWidthsInterpolation(), counts,
                                                 f"{where} widths") * scale)
        api = UsdGeom.PrimvarsAPI(prim)
        for name, key, fn in (("displayColor", "colors", lambda a: a), ("displayOpacity", "transparency", lambda a: 1.0 - a)):
            pv = api.GetPrimvar(name)
            vals = pv.ComputeFlattened(time) if pv and pv.HasValue() else None
            if vals is not None and len(vals):
                parts[key].append(fn(_per_point(np.asarray(vals, np.float64), pv.GetInterpolation(), counts,
                                                f"{where} primvars:{name}")))
    n = len(parts["counts"])
    if n == 0:
        raise StrandFormatError(f"{path}: no BasisCurves prim in this USD stage")
    extra = {k: np.concatenate(parts[k]) for k in ("thickness", "colors", "transparency") if len(parts[k]) == n}
    info = stage.GetRootLayer().documentation
    return StrandSet(np.concatenate(parts["points"]), np.concatenate(parts["counts"]), info=info, **extra)
