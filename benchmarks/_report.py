"""Shared by the benchmark scripts: the machine a figure came from, timed loops, ``--set`` overrides, and writing the JSON report."""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def machine_info(**extra: Any) -> dict[str, Any]:
    """CPU count, platform, Python and the 1-minute load average, plus ``extra`` (e.g. library versions)."""
    return {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
            "load_avg_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None, **extra}


def write_json(path: Path | None, report: dict[str, Any]) -> dict[str, Any]:
    """Write ``report`` as indented JSON to ``path`` (parents created) unless it is None; returns it."""
    if path is not None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(report, indent=2))
    return report


def timed_calls(fn: Callable[[], Any], steps: int, max_seconds: float | None = None,
                sync: Callable[[], None] | None = None) -> tuple[int, float, float]:
    """Call ``fn`` ``steps`` times, or fewer (at least once) once ``max_seconds`` have passed; then ``sync``
    (e.g. ``torch.cuda.synchronize``). Returns (calls, wall seconds, CPU seconds of this process)."""
    c0, t0, n = time.process_time(), time.perf_counter(), 0
    while n < steps and (n == 0 or max_seconds is None or time.perf_counter() - t0 < max_seconds):
        fn()
        n += 1
    if sync is not None:
        sync()
    return n, time.perf_counter() - t0, time.process_time() - c0


def parse_sets(items: list[str]) -> dict:
    """``a.b=v`` strings to a nested dict of overrides (values parsed as JSON where they parse)."""
    out: dict = {}
    for item in items:
        key, _, raw = item.partition("=")
        if not _:
            raise SystemExit(f"--set {item!r}: expected KEY=VALUE")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        node = out
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
    return out
