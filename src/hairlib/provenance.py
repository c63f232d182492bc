"""Fingerprints of hairlib's own code, so Snakemake reruns a stage when the code it runs changes.

Snakemake reruns a job when its params change; each rule passes ``entry_hash("<module>:<function>")``
of its entry function as a param. The hash covers that function's source and the import closure of
the hairlib modules it imports (in its body and at the top of its module), found by reading the
sources (``ast``), never by importing them. So an edit to ``hairlib/metrics/strands.py`` reruns
evaluation but not rendering, and an edit to ``preprocess/segnet.py`` reruns the segnet and masks
rules but not the head fit.
"""

from __future__ import annotations

import ast
import hashlib
import json
import platform
import sys
from functools import lru_cache
from pathlib import Path

_ROOT = Path(__file__).resolve().parent
_PKG = "hairlib"


def _module_file(name: str) -> Path | None:
    """The source file of hairlib module ``name`` (dotted, starting with 'hairlib'), or None."""
    parts = name.split(".")
    if parts[0] != _PKG:
        return None
    base = _ROOT.joinpath(*parts[1:])
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    return None


def _imports(nodes: list[ast.AST], module: str, is_pkg: bool) -> set[str]:
    """Dotted hairlib module names imported by the statements ``nodes`` of ``module``."""
    out: set[str] = set()
    pkg = module if is_pkg else module.rpartition(".")[0]
    for top in nodes:
        for node in ast.walk(top):
            if isinstance(node, ast.Import):
                out.update(a.name for a in node.names if a.name.split(".")[0] == _PKG)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")
                    base = base[: len(base) - (node.level - 1)]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                if mod.split(".")[0] != _PKG:
                    continue
                out.add(mod)
                out.update(f"{mod}.{a.name}" for a in node.names)  # `from pkg import submodule`
    return {m for m in out if _module_file(m) is not None}


def _with_parents(name: str) -> set[str]:
    parts = name.split(".")
    return {".".join(parts[:k]) for k in range(1, len(parts) + 1)}


@lru_cache(maxsize=None)
def module_closure(name: str) -> tuple[str, ...]:
    """Every hairlib module that importing ``name`` may load (its imports, anywhere in its source,
    their imports, and each one's parent packages), sorted."""
    seen: set[str] = set()
    todo = [name]
    while todo:
        m = todo.pop()
        for mm in _with_parents(m):
            if mm in seen or _module_file(mm) is None:
                continue
            seen.add(mm)
            f = _module_file(mm)
            tree = ast.parse(f.read_text(), filename=str(f))
            todo.extend(_imports([tree], mm, f.name == "__init__.py"))
    return tuple(sorted(seen))


@lru_cache(maxsize=None)
def entry_hash(entry: str) -> str:
    """SHA-256 (first 16 hex digits) of one rule's entry function and the code it runs.

    Args:
        entry: "hairlib.pipeline.<stage>:<function>". Hashed: the function's own source, the
            module-level statements of its module (imports, constants), and the sources of the
            import closure of the hairlib modules imported there and in the function body.
    Raises:
        ValueError: no such module or function.
    """
    module, _, func = entry.partition(":")
    f = _module_file(module)
    if f is None or not func:
        raise ValueError(f"entry_hash: {entry!r} is not 'hairlib.<module>:<function>' of an existing module")
    tree = ast.parse(f.read_text(), filename=str(f))
    fn = [n for n in tree.body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.name == func]
    if not fn:
        raise ValueError(f"entry_hash: {module} has no function {func!r}")
    top = [n for n in tree.body if not isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))]
    h = hashlib.sha256()
    h.update(ast.dump(fn[0]).encode())
    h.update("".join(ast.dump(n) for n in top).encode())
    mods: set[str] = set(_with_parents(module)) - {module}
    for m in _imports(fn + top, module, f.name == "__init__.py"):
        mods.update(module_closure(m))
    for m in sorted(mods - {module}):
        h.update(m.encode())
        h.update(_module_file(m).read_bytes())
    return h.hexdigest()[:16]


def entry_modules(entry: str) -> tuple[str, ...]:
    """The hairlib modules :func:`entry_hash` reads for ``entry`` (besides the entry's own module)."""
    module, _, func = entry.partition(":")
    f = _module_file(module)
    tree = ast.parse(f.read_text(), filename=str(f))
    fn = [n for n in tree.body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.name == func]
    top = [n for n in tree.body if not isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))]
    mods: set[str] = set(_with_parents(module)) - {module}
    for m in _imports(fn + top, module, f.name == "__init__.py"):
        mods.update(module_closure(m))
    return tuple(sorted(mods - {module}))


def package_hash(*modules: str) -> str:
    """SHA-256 (16 hex digits) of the import closures of ``modules`` (dotted names): the code
    fingerprint of a training run's key."""
    h = hashlib.sha256()
    mods: set[str] = set()
    for m in modules:
        mods.update(module_closure(m))
    for m in sorted(mods):
        h.update(m.encode())
        h.update(_module_file(m).read_bytes())
    return h.hexdigest()[:16]


def run_info() -> dict:
    """Versions and machine facts written beside outputs."""
    from . import __version__

    info = {"hairlib": __version__, "python": sys.version.split()[0], "platform": platform.platform(),
            "machine": platform.machine()}
    for mod in ("numpy", "torch", "mitsuba", "snakemake"):
        try:
            info[mod] = __import__(mod).__version__
        except Exception:  # noqa: BLE001 - a missing optional module is simply not reported
            pass
    return info


def write_json(path: Path, data: dict) -> None:
    Path(path).write_text(json.dumps(data, indent=2, sort_keys=True, default=str) + "\n")
