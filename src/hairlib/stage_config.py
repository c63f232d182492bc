"""Typed stage configs: one frozen dataclass per stage, one instance per profile, config keys override fields.

Each stage defines ``@dataclass(frozen=True) class <Stage>Config`` (a docstring under each field,
``Literal`` for choices) and a dict ``PROFILES = {"test": ..., "preview": ..., "paper": ...}`` of
instances in its own ``config.py``; :data:`hairlib.profiles.STAGES` registers it. The workflow
calls :func:`hairlib.profiles.stage_config` with the subject's config keys; the resolved object
is what the entry function receives, what :func:`write_config` records as ``config.json`` beside
the outputs, and what :func:`config_hash` puts into a run key.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import typing
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin

C = TypeVar("C")


def _coerce(value: Any, tp: Any, key: str) -> Any:
    """``value`` converted to the field type ``tp`` (tuples from lists, floats from ints), or ValueError naming ``key``."""
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin is Literal:
        if value not in get_args(tp):
            raise ValueError(f"config key '{key}': {value!r} is not one of {list(get_args(tp))}")
        return value
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(value, a, key)
            except ValueError as e:
                errors.append(str(e))
        raise ValueError(errors[0] if errors else f"config key '{key}': {value!r} has the wrong type")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"config key '{key}': expected a list, got {value!r}")
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ValueError(f"config key '{key}': expected {len(args)} values, got {list(value)!r}")
        return tuple(_coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise ValueError(f"config key '{key}': expected a mapping, got {value!r}")
        return dict(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ValueError(f"config key '{key}': expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"config key '{key}': expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"config key '{key}': expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ValueError(f"config key '{key}': expected a string, got {value!r}")
        return value
    if dataclasses.is_dataclass(tp) and isinstance(value, dict):
        return override(tp(), value, key)  # type: ignore[operator]
    return value


def override(cfg: C, overrides: dict[str, Any] | None, key: str) -> C:
    """A copy of the frozen dataclass ``cfg`` with the non-None ``overrides`` applied.

    Args:
        cfg: the profile's instance.
        overrides: config keys (field names) and values; nested dataclass fields take a mapping.
        key: the config path of this block, e.g. ``subjects[s1].coarse``, for error messages.
    Raises:
        ValueError: an unknown field, or a value of the wrong type or outside a ``Literal``'s choices,
            naming ``key.field``.
    """
    if not overrides:
        return cfg
    hints = typing.get_type_hints(type(cfg))
    names = {f.name for f in dataclasses.fields(cfg)}  # type: ignore[arg-type]
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ValueError(f"config key '{key}': unknown key(s) {unknown}; known: {sorted(names)}")
    changes: dict[str, Any] = {}
    for name, value in overrides.items():
        if value is None:
            continue
        current = getattr(cfg, name)
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            changes[name] = override(current, value, f"{key}.{name}")
        else:
            changes[name] = _coerce(value, hints[name], f"{key}.{name}")
    out = dataclasses.replace(cfg, **changes)  # type: ignore[type-var]
    check = getattr(out, "validate", None)
    if callable(check):
        check()
    return out


def config_dict(cfg: Any) -> dict[str, Any]:
    """The config as plain JSON-able data (tuples become lists), plus its class name."""
    return {"__config__": type(cfg).__name__, **json.loads(json.dumps(dataclasses.asdict(cfg), default=str))}


def config_hash(cfg: Any) -> str:
    """SHA-256 (16 hex digits) of :func:`config_dict`, for run keys."""
    return hashlib.sha256(json.dumps(config_dict(cfg), sort_keys=True).encode()).hexdigest()[:16]


def write_config(cfg: Any, path: str | Path) -> Path:
    """Write ``config.json`` (the resolved config) to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(config_dict(cfg), indent=2, sort_keys=True) + "\n")
    return path


def read_config(cls: type[C], path: str | Path) -> C:
    """The config of class ``cls`` written by :func:`write_config` at ``path``."""
    data = json.loads(Path(path).read_text())
    data.pop("__config__", None)
    return override(cls(), data, str(path))  # type: ignore[call-arg]
