"""Run every benchmark script and collect its JSON into benchmarks/reports/.

Targets (2-core CPU): metrics 50k x 100 vs 50k x 100 under 30 s; a synthetic subject of
32 views at 256 px with 10k strands (RGB, masks, depth) under 3 minutes (512 px reported too).
The prior's trainings record iterations per second per profile (strand VAE: test, preview and
paper sizes, the paper one capped at 30 s of steps on a CPU; diffusion U-Net likewise, 60 s).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPORTS = HERE / "reports"

RUNS = [
    ("bench_metrics.py", ["--strands", "50000", "--points", "100"], "metrics_50k.json"),
    ("bench_synth.py", ["--views", "32", "--size", "256", "--strands", "10000"], "synth_32x256_10k.json"),
    ("bench_synth.py", ["--views", "32", "--size", "512", "--strands", "10000"], "synth_32x512_10k.json"),
    ("bench_vae.py", ["--steps", "300", "--max-seconds", "30"], "bench_vae.json"),
    ("bench_diffusion.py", ["--profiles", "test", "preview", "paper", "--steps", "20", "--max-seconds", "60",
                            "--warmup", "1"], "bench_diffusion.json"),
]


def main() -> int:
    REPORTS.mkdir(exist_ok=True)
    failed = 0
    for script, args, out in RUNS:
        cmd = [sys.executable, str(HERE / script), *args, "--json", str(REPORTS / out)]
        print("$", " ".join(cmd), flush=True)
        failed += subprocess.run(cmd).returncode != 0
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
