"""Shared by the benchmark scripts: the machine a figure came from, and writing the JSON report."""

from __future__ import annotations

import json
import os
import platform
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
