"""Fingerprints of hairlib's own code, so Snakemake reruns a stage when the code it runs changes.

Snakemake reruns a job when its params change; each rule passes ``code_hash(<subpackages>)``
as a param, so an edit to, say, ``hairlib/metrics/*.py`` reruns evaluation but not rendering.
"""

from __future__ import annotations

import hashlib
import json
import platform
import sys
from functools import lru_cache
from pathlib import Path

_ROOT = Path(__file__).resolve().parent


@lru_cache(maxsize=None)
def code_hash(*parts: str) -> str:
    """SHA-256 (first 16 hex digits) over the sources of the named subpackages/modules.

    Args:
        parts: names under ``hairlib`` such as "io", "synth" or "profiles" (a package is
            hashed with every ``.py`` file below it). The top-level ``profiles.py`` and
            ``__init__.py`` are always included.
    """
    h = hashlib.sha256()
    files: list[Path] = [_ROOT / "__init__.py", _ROOT / "profiles.py"]
    for part in parts:
        p = _ROOT / part
        if p.is_dir():
            files.extend(sorted(p.rglob("*.py")))
        elif p.with_suffix(".py").is_file():
            files.append(p.with_suffix(".py"))
        else:
            raise ValueError(f"code_hash: no hairlib module or package named {part!r}")
    for f in files:
        h.update(str(f.relative_to(_ROOT)).encode())
        h.update(f.read_bytes())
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
