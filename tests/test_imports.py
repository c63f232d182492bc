"""Every hairlib module imports on its own, the import graph has no cycle, and package __init__
files stay light so that code fingerprints (hairlib.provenance.entry_hash) stay narrow."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import hairlib
from hairlib.provenance import _imports, _module_file, entry_modules

PKG_ROOT = Path(hairlib.__file__).resolve().parent


def _all_modules() -> list[str]:
    mods = []
    for f in sorted(PKG_ROOT.rglob("*.py")):
        parts = list(f.relative_to(PKG_ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods.append(".".join(parts))
    return mods


def _ancestors(m: str) -> set[str]:
    p = m.split(".")
    return {".".join(p[:k]) for k in range(1, len(p) + 1)}


def _graph(module_level_only: bool) -> dict[str, set[str]]:
    """Edges m -> d for hairlib modules d that m imports (module-level statements only, or anywhere
    in its source), plus d's parent packages (importing a.b.c runs a.b's __init__); a module's own
    ancestors are left out (Python initialises them first, whatever the module imports)."""
    g = {}
    for m in _all_modules():
        f = _module_file(m)
        tree = ast.parse(f.read_text(), filename=str(f))
        nodes = [n for n in tree.body if not isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))] \
            if module_level_only else [tree]
        deps = _imports(nodes, m, f.name == "__init__.py")
        deps |= {a for d in deps for a in _ancestors(d)}
        g[m] = deps - _ancestors(m)
    return g


def _cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]
    sys.setrecursionlimit(max(10000, sys.getrecursionlimit()))

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_among_module_level_imports():
    assert _cycles(_graph(module_level_only=True)) == []


def test_no_import_cycle_counting_imports_inside_functions():
    """Lazy imports inside functions too (they widen code fingerprints the same way): e.g. the old
    head.fit <-> preprocess.normalise, masks <-> segnet, flame_io <-> model pairs."""
    assert _cycles(_graph(module_level_only=False)) == []


def test_cycle_detector_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_every_module_imports_alone():
    """Each module in a fresh interpreter state (sys.modules cleared of hairlib between modules)."""
    mods = _all_modules()
    code = (
        "import importlib, sys, traceback\n"
        f"mods = {mods!r}\n"
        "bad = []\n"
        "for m in mods:\n"
        "    for k in [k for k in sys.modules if k == 'hairlib' or k.startswith('hairlib.')]:\n"
        "        del sys.modules[k]\n"
        "    try:\n"
        "        importlib.import_module(m)\n"
        "    except Exception:\n"
        "        bad.append(m + ': ' + traceback.format_exc().splitlines()[-1])\n"
        "print('\\n'.join(bad))\n"
        "sys.exit(1 if bad else 0)\n"
    )
    env = dict(os.environ, OMP_NUM_THREADS="1")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr


def test_every_from_import_of_hairlib_names_something_that_exists():
    """``from hairlib.x import name`` anywhere in the package, tests and benchmarks, including inside
    functions (lazy imports a module-import test never runs): ``name`` is an attribute or a
    submodule of hairlib.x. Catches callers left behind when code moves."""
    import importlib

    repo = PKG_ROOT.parent.parent
    files = sorted(PKG_ROOT.rglob("*.py")) + sorted((repo / "tests").glob("*.py")) + \
        sorted((repo / "benchmarks").glob("*.py")) + sorted((repo / "workflow" / "scripts").glob("*.py"))
    wanted: dict[str, set[tuple[str, str]]] = {}
    for f in files:
        tree = ast.parse(f.read_text(), filename=str(f))
        is_pkg = f.name == "__init__.py"
        if f.is_relative_to(PKG_ROOT):
            parts = list(f.relative_to(PKG_ROOT.parent).with_suffix("").parts)
            here = ".".join(parts[:-1] if is_pkg else parts)
        else:
            here = None
        for node in ast.walk(tree):
            if not isinstance(node, ast.ImportFrom):
                continue
            if node.level:
                if here is None:
                    continue
                base = (here if is_pkg else here.rpartition(".")[0]).split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "hairlib":
                continue
            for a in node.names:
                wanted.setdefault(mod, set()).add((a.name, f"{f.name}:{node.lineno}"))
    missing = []
    for mod, names in sorted(wanted.items()):
        try:
            m = importlib.import_module(mod)
        except ImportError as e:
            missing += [f"{where}: {mod} ({e})" for _, where in names]
            continue
        for name, where in sorted(names):
            if name != "*" and not hasattr(m, name) and _module_file(f"{mod}.{name}") is None:
                missing.append(f"{where}: from {mod} import {name}")
    assert not missing, "\n".join(missing)


def test_orientation_cli_path_does_not_import_torch():
    """`hairlib orient` (the Gabor path) loads no torch: importing it costs seconds."""
    code = ("import sys, hairlib.cli, hairlib.preprocess.orientation, hairlib.io.images; "
            "sys.exit(1 if 'torch' in sys.modules else 0)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, "torch was imported: " + p.stderr


def test_light_packages_import_no_torch():
    """Package __init__ files and numpy-level modules stay free of torch."""
    for m in ("hairlib.head", "hairlib.head.transform", "hairlib.geometry", "hairlib.geometry.rigs",
              "hairlib.geometry.similarity", "hairlib.preprocess", "hairlib.io.landmarks", "hairlib.io.masks"):
        p = subprocess.run([sys.executable, "-c", f"import sys, {m}; sys.exit(1 if 'torch' in sys.modules else 0)"],
                           capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, f"{m} imports torch: {p.stderr}"


def test_head_fit_fingerprint_does_not_cover_segnet():
    mods = entry_modules("hairlib.pipeline.preprocess:head_fit")
    assert "hairlib.head.fit" in mods and "hairlib.geometry.cameras" in mods
    assert not any(m.startswith("hairlib.preprocess") for m in mods), mods
    assert "hairlib.preprocess.segnet" in entry_modules("hairlib.pipeline.preprocess:masks")


@pytest.mark.parametrize("edited,changes", [("preprocess/segnet.py", False), ("head/fit.py", True),
                                            ("geometry/cameras.py", True)])
def test_entry_hash_of_head_fit_after_an_edit(tmp_path, edited, changes):
    """entry_hash("hairlib.pipeline.preprocess:head_fit") in a scratch copy of the package: an edit to
    preprocess/segnet.py leaves it alone; an edit to the head fit or the camera code changes it."""
    copy = tmp_path / "src" / "hairlib"
    shutil.copytree(PKG_ROOT, copy, ignore=shutil.ignore_patterns("__pycache__"))
    code = ("import hairlib; from hairlib.provenance import entry_hash; "
            f"assert hairlib.__file__.startswith({str(copy)!r}), hairlib.__file__; "
            "print(entry_hash('hairlib.pipeline.preprocess:head_fit'))")

    def run() -> str:
        env = dict(os.environ, PYTHONPATH=str(copy.parent))
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path,
                           timeout=300)
        assert p.returncode == 0, p.stderr
        return p.stdout.strip()

    before = run()
    f = copy / edited
    f.write_text(f.read_text() + "\n# an edit\nEDITED = 1\n")
    after = run()
    assert (after != before) == changes, (edited, before, after)
