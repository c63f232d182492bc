"""Stand-alone Blender worker (runs with the interpreter of the ``bpy`` venv, not hairlib's).

``bpy`` 4.5 (Blender as a Python module) needs Python 3.11 and its own numpy, so hairlib runs this
file as a script with ``.venv-bpy/bin/python`` (``hairlib.export.blender``). It imports only json,
sys, numpy and bpy.

Usage::

    <venv>/bin/python bpy_worker.py REQUEST.json RESPONSE.json

REQUEST ``{"mode": "write_alembic", "npz": path, "out": path.abc, "scale": 100.0, "props": {...}}``:
the npz holds ``points`` (P, 3) float32 metres in hairlib's frame (y up), ``counts`` (N,) int,
``radius`` (P,) float32 metres, optionally ``root_uv`` (N, 2) float32. One hair-curves object is
built (Blender z up: hairlib (x, y, z) -> Blender (x, -z, y), which Blender's Alembic writer turns
back into y up), ``radius`` becomes the Alembic widths, ``props`` and the per-curve arrays
``groom_id`` and ``groom_root_uv`` become custom properties that the writer stores as Alembic user
properties; positions and radii are multiplied by ``scale`` (100: metres -> Unreal's cm) before
``wm.alembic_export`` (whose own ``global_scale`` would only scale the transform, not the points).

REQUEST ``{"mode": "read", "path": file}``: imports a ``.abc``, ``.usd*``, ``.ply`` or ``.obj`` into an
empty scene and reports per object its type and counts: hair curves -> ``curves`` / ``points`` and,
with ``"positions": true``, ``positions`` (the first 1000 points, Blender frame, file units);
meshes -> ``vertices`` / ``edges``; plus the custom property names. RESPONSE ``{"bpy": version,
"objects": [...]}`` or ``{"error": message}``.
"""

import json
import sys


def _write_alembic(req):
    import bpy
    import numpy as np

    bpy.ops.wm.read_factory_settings(use_empty=True)
    z = np.load(req["npz"])
    pts, counts, radius = z["points"].astype(np.float32), z["counts"].astype(np.int64), z["radius"].astype(np.float32)
    curves = bpy.data.hair_curves.new("hair")
    curves.add_curves([int(c) for c in counts])
    k = float(req.get("scale", 1.0))  # applied to the positions and widths themselves, not as an xform scale
    blender = k * np.stack([pts[:, 0], -pts[:, 2], pts[:, 1]], axis=1).astype(np.float32)
    curves.position_data.foreach_set("vector", blender.ravel())
    rad = curves.attributes.get("radius") or curves.attributes.new("radius", "FLOAT", "POINT")
    rad.data.foreach_set("value", (k * radius).astype(np.float32))
    for key, value in (req.get("props") or {}).items():
        curves[key] = value
    curves["groom_id"] = [int(i) for i in range(len(counts))]
    if "root_uv" in z.files:
        curves["groom_root_uv"] = [float(v) for v in z["root_uv"].astype(np.float32).ravel()]
    ob = bpy.data.objects.new("hair", curves)
    bpy.context.scene.collection.objects.link(ob)
    bpy.ops.wm.alembic_export(filepath=req["out"], export_custom_properties=True, global_scale=1.0, start=1, end=1)
    return {"curves": len(curves.curves), "points": len(curves.points)}


def _read(req):
    import bpy
    import numpy as np

    bpy.ops.wm.read_factory_settings(use_empty=True)
    path = req["path"]
    ext = path.lower().rsplit(".", 1)[-1]
    if ext == "abc":
        bpy.ops.wm.alembic_import(filepath=path)
    elif ext in ("usd", "usda", "usdc", "usdz"):
        bpy.ops.wm.usd_import(filepath=path)
    elif ext == "ply":
        bpy.ops.wm.ply_import(filepath=path)
    elif ext == "obj":
        bpy.ops.wm.obj_import(filepath=path)
    else:
        raise ValueError(f"{path}: no Blender importer for .{ext}")
    out = []
    for ob in bpy.data.objects:
        rec = {"name": ob.name, "type": ob.type, "props": sorted(ob.data.keys()) if ob.data is not None else [],
               "matrix_scale": list(ob.matrix_world.to_scale())}
        if ob.type == "CURVES":
            rec.update(curves=len(ob.data.curves), points=len(ob.data.points))
            if req.get("positions"):
                p = np.zeros(len(ob.data.points) * 3, np.float32)
                ob.data.position_data.foreach_get("vector", p)
                rec["positions"] = p.reshape(-1, 3)[:1000].tolist()
                rec["sizes"] = [len(c.points) for c in ob.data.curves][:1000]
        elif ob.type == "MESH":
            rec.update(vertices=len(ob.data.vertices), edges=len(ob.data.edges), faces=len(ob.data.polygons))
        elif ob.type == "CURVE":
            rec.update(curves=len(ob.data.splines), points=sum(len(s.points) for s in ob.data.splines))
        out.append(rec)
    return {"objects": out}


def main(argv):
    req_path, resp_path = argv[1], argv[2]
    with open(req_path) as f:
        req = json.load(f)
    try:
        import bpy

        if req.get("mode") == "write_alembic":
            resp = _write_alembic(req)
        elif req.get("mode") == "read":
            resp = _read(req)
        else:
            raise ValueError(f"unknown mode {req.get('mode')!r}")
        resp["bpy"] = ".".join(map(str, bpy.app.version))
    except Exception as e:  # noqa: BLE001 - reported to the caller, which raises
        resp = {"error": f"{type(e).__name__}: {e}"}
    with open(resp_path, "w") as f:
        json.dump(resp, f)
    return 0 if "error" not in resp else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
