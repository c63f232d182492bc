"""Time ``hairlib orient IMAGE OUT.png`` as a whole process (interpreter start, imports, Gabor map, PNG).

    python benchmarks/bench_orient_cli.py --size 512 --repeats 5 --json benchmarks/reports/orient_cli.json

Target (issue #12, this 2-core machine): a 512 x 512 image in under 1 s as a whole process. The
Gabor path imports no torch (hairlib.cli and hairlib.preprocess.orientation import it nowhere;
tests/test_imports.py checks it). For comparison the same run times ``python -c "import torch"``
(what the command used to pay on top) and the bare imports of the command's modules. Each
figure is the median of ``--repeats`` processes after one untimed warm-up (file cache); wall and
CPU seconds (user + system of the child) are both reported, with the load averages before and
after: on the shared machine the wall time depends on the other users' load, the CPU time less so.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402

TARGET_S = 1.0


def _texture(size: int, seed: int = 0) -> np.ndarray:
    """(size, size, 3) uint8 smoothed random noise with some strand-like streaks (fixed seed)."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.random((size, size)).astype(np.float32), (0, 0), 1.5)
    streaks = cv2.GaussianBlur(rng.random((size, size)).astype(np.float32), (0, 0), sigmaX=1.0, sigmaY=8.0)
    g = np.clip(255 * (0.5 * img / img.max() + 0.5 * streaks / streaks.max()), 0, 255).astype(np.uint8)
    return np.repeat(g[:, :, None], 3, axis=2)


def _time_process(cmd: list[str], repeats: int) -> dict:
    """Median wall and CPU seconds of ``cmd`` run ``repeats`` times (after one untimed run)."""
    subprocess.run(cmd, check=True, capture_output=True)
    walls, cpus = [], []
    for _ in range(repeats):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        walls.append(time.perf_counter() - t0)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append((r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime))
    return {"wall_s_median": round(statistics.median(walls), 4), "cpu_s_median": round(statistics.median(cpus), 4),
            "wall_s": [round(w, 4) for w in walls], "cpu_s": [round(c, 4) for c in cpus]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args()

    hairlib_cmd = Path(sys.executable).with_name("hairlib")
    entry = [str(hairlib_cmd)] if hairlib_cmd.is_file() else [sys.executable, "-c",
                                                              "import sys; from hairlib.cli import main; sys.exit(main())"]
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench_orient_cli_") as tmp:
        img = Path(tmp) / "image.png"
        cv2.imwrite(str(img), _texture(a.size)[:, :, ::-1])
        orient = _time_process(entry + ["orient", str(img), str(Path(tmp) / "out.png")], a.repeats)
        ok = cv2.imread(str(Path(tmp) / "out.png")) is not None
    imports = _time_process([sys.executable, "-c", "import hairlib.cli, hairlib.preprocess.orientation, hairlib.io.images"],
                            a.repeats)
    torch_import = _time_process([sys.executable, "-c", "import torch"], a.repeats)
    torch_loaded = subprocess.run([sys.executable, "-c", "import sys, hairlib.cli, hairlib.preprocess.orientation; "
                                   "print('torch' in sys.modules)"], capture_output=True, text=True).stdout.strip()
    report = {
        "command": f"python benchmarks/bench_orient_cli.py --size {a.size} --repeats {a.repeats}"
                   + (f" --json {a.json}" if a.json else ""),
        "what": f"hairlib orient on a {a.size}x{a.size} RGB image, whole process (median of {a.repeats} after a warm-up)",
        "target_s": TARGET_S,
        "orient_process": orient,
        "meets_target_wall": orient["wall_s_median"] < TARGET_S,
        "meets_target_cpu": orient["cpu_s_median"] < TARGET_S,
        "imports_only_process": imports,
        "torch_import_process": torch_import,
        "torch_in_sys_modules_after_cli_imports": torch_loaded == "True",
        "output_png_written": ok,
        "load_avg_before": [round(x, 2) for x in load_before],
        "load_avg_after": [round(x, 2) for x in os.getloadavg()],
        "machine": machine_info(numpy=np.__version__, opencv=cv2.__version__),
    }
    write_json(a.json, report)
    print(f"hairlib orient {a.size}^2: wall {orient['wall_s_median']:.3f} s, CPU {orient['cpu_s_median']:.3f} s "
          f"(target {TARGET_S} s); imports alone {imports['wall_s_median']:.3f} s wall; "
          f"'import torch' {torch_import['wall_s_median']:.3f} s wall; load {load_before[0]:.1f} -> {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
