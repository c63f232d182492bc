#!/usr/bin/env python3
"""CI check: `snakemake --lint` may report only the lints listed in .ci/lint-allow.txt.

Usage: python .ci/lint.py [snakemake executable]   (exit 0: only allowed lints; 1: others, listed)
"""

from __future__ import annotations

import fnmatch
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def allowed() -> list[tuple[str, str]]:
    out = []
    for line in (ROOT / ".ci" / "lint-allow.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            title, _, scope = line.partition(" @ ")
            out.append((title.strip(), scope.strip()))
    return out


def parse(text: str) -> list[tuple[str, str]]:
    """(scope, title) of every lint in `snakemake --lint`'s text output; scope 'rule NAME' or 'snakefile PATH'."""
    found, scope = [], None
    for line in text.splitlines():
        m = re.match(r"Lints for (rule \S+|snakefile \S+?)(?: \(line.*)?:$", line.strip())
        if m:
            scope = m.group(1)
            continue
        m = re.match(r"\s+\* (.+?)\.?:$", line)
        if m and scope:
            found.append((scope, m.group(1)))
    return found


def is_allowed(scope: str, title: str, allow: list[tuple[str, str]]) -> bool:
    for t, s in allow:
        kind, _, pat = s.partition(" ")
        if t != title or not scope.startswith(kind + " "):
            continue
        name = scope.split(" ", 1)[1]
        if (kind == "rule" and fnmatch.fnmatch(name, pat)) or (kind == "snakefile" and name.endswith(pat)):
            return True
    return False


def main() -> int:
    exe = sys.argv[1] if len(sys.argv) > 1 else str(ROOT / ".venv" / "bin" / "snakemake")
    with tempfile.TemporaryDirectory() as work:
        proc = subprocess.run([exe, "--lint", "--configfile", str(ROOT / "config.yaml"), "-s", str(ROOT / "Snakefile"),
                               "-d", work], capture_output=True, text=True, cwd=ROOT)
    text = proc.stdout + proc.stderr
    if "Lints for" not in text and proc.returncode != 0:
        print(text)
        print("lint: snakemake --lint failed before linting")
        return 1
    lints = parse(text)
    bad = [(s, t) for s, t in lints if not is_allowed(s, t, allowed())]
    print(f"snakemake --lint: {len(lints)} lint(s), {len(lints) - len(bad)} in the allow-list (.ci/lint-allow.txt)")
    for s, t in bad:
        print(f"  NOT ALLOWED: {s}: {t}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
