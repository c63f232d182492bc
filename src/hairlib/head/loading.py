"""Read a head model from disk: hairlib's ``.npz`` (:meth:`HeadModel.save`) or a FLAME ``.pkl``
(:mod:`hairlib.head.flame_io`). Above both :mod:`hairlib.head.model` and :mod:`hairlib.head.flame_io`,
so neither imports the other's reader.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hairlib.head.model import _ARRAY_KEYS, HeadModel

FLAME_LANDMARK_FILES = ("landmark_embedding.npy", "flame_static_embedding.pkl")
FLAME_SCALP_FILES = ("scalp.npz", "scalp_uv.npz")


def load_head_model(path: str | Path, *, landmarks: str | Path | None = None, scalp: str | Path | None = None,
                    num_shape: int | None = None) -> HeadModel:
    """Read a model written by :meth:`HeadModel.save` (``.npz``) or a FLAME ``.pkl``.

    A ``.pkl`` is a FLAME ``generic_model.pkl`` read by :func:`hairlib.head.flame_io.load_flame`;
    ``landmarks`` / ``scalp`` default to the first of :data:`FLAME_LANDMARK_FILES` /
    :data:`FLAME_SCALP_FILES` found beside it, ``num_shape`` to all 300 shape components
    (``landmarks``, ``scalp`` and ``num_shape`` apply to ``.pkl`` only). Bad files raise
    ValueError naming the file and the offending key.
    """
    path = Path(path)
    if path.suffix == ".pkl":
        from hairlib.head.flame_io import load_flame

        def beside(given, names, what):
            if given is not None:
                return Path(given)
            for n in names:
                if (path.parent / n).is_file():
                    return path.parent / n
            raise ValueError(f"{path}: FLAME model needs a {what} file: none given and none of {list(names)} "
                             f"beside it")

        return load_flame(path, beside(landmarks, FLAME_LANDMARK_FILES, "landmark embedding"),
                          beside(scalp, FLAME_SCALP_FILES, "scalp region"), num_shape=num_shape)
    if path.suffix != ".npz":
        raise ValueError(f"{path}: unsupported head model format '{path.suffix}' (expected .npz)")
    if not path.is_file():
        raise ValueError(f"{path}: no such head model file")
    try:
        data = np.load(path, allow_pickle=False)
    except Exception as exc:  # zip/npy errors come in many types
        raise ValueError(f"{path}: not a readable .npz ({exc})") from exc
    with data:
        missing = [k for k in _ARRAY_KEYS if k not in data.files]
        if missing:
            raise ValueError(f"{path}: missing key(s) {missing}")
        arrays = {k: data[k] for k in _ARRAY_KEYS}
        name = str(data["name"]) if "name" in data.files else "hairlib-head"
        try:
            meta = json.loads(str(data["meta_json"])) if "meta_json" in data.files else {}
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: key 'meta_json': invalid JSON ({exc})") from exc
    for key in ("head_center",):
        if key in meta:
            meta[key] = np.asarray(meta[key], dtype=np.float64)
    try:
        return HeadModel(**arrays, name=name, meta=meta)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc
