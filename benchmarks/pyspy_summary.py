"""Shares of a py-spy raw profile (plain or .gz): by the deepest hairlib frame, and (with --native) the backward
pass by autograd node.

    py-spy record --pid PID --duration 30 --rate 50 --format raw -o prof.txt            # Python frames
    py-spy record --pid PID --duration 25 --rate 40 --native --format raw -o prof_native.txt
    python benchmarks/pyspy_summary.py prof.txt prof_native.txt > report.txt
"""

from __future__ import annotations

import collections
import gzip
import re
import sys


def read(path: str):
    for line in (gzip.open(path, "rt") if path.endswith(".gz") else open(path)):
        stack, _, n = line.rstrip().rpartition(" ")
        yield stack.split(";"), int(n)


def by_hairlib_frame(path: str, top: int = 20) -> list[str]:
    c: collections.Counter = collections.Counter()
    tot = 0
    for frames, n in read(path):
        tot += n
        key = next((f for f in reversed(frames) if "hairlib" in f or "fine.py" in f), frames[-1])
        c[key[:140]] += n
    return [f"{path}: {tot} samples, main thread, by the deepest hairlib frame"] + \
           [f"{v / tot:6.1%} {k}" for k, v in c.most_common(top)]


def backward_nodes(path: str, top: int = 15) -> list[str]:
    c: collections.Counter = collections.Counter()
    tot = bw = 0
    for frames, n in read(path):
        tot += n
        if not any("_engine_run_backward" in f for f in frames):
            continue
        bw += n
        key = "(no autograd node in the stack)"
        for f in frames:
            m = re.search(r"generated::(\w+Backward\w*)|(\w+Backward\d*)", f)
            if m:
                key = m.group(1) or m.group(2)
        c[key] += n
    return [f"{path}: backward {bw / max(tot, 1):.1%} of {tot} samples; by autograd node"] + \
           [f"{v / max(bw, 1):6.1%} {k}" for k, v in c.most_common(top)]


if __name__ == "__main__":
    print("\n".join(by_hairlib_frame(sys.argv[1])))
    if len(sys.argv) > 2:
        print()
        print("\n".join(backward_nodes(sys.argv[2])))
