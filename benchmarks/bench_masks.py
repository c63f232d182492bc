"""Time the ``learned`` and ``onnx`` mask backends per view on a 512 x 512 image.

    python benchmarks/bench_masks.py --size 512 --repeats 5 --json results/bench_masks.json

Per view = backend.predict (resize, normalise, network, softmax, resize back) plus
post-processing (threshold, holes, islands, bust). ``learned``: the SegNet of the chosen
profile (``--model segnet.pt``, else randomly initialised weights of the same architecture:
the time does not depend on the weights) at its input size. ``onnx``: the same SegNet
exported to ONNX and run by onnxruntime (CPU provider), once at the segnet's input size and
once at ``--onnx-input`` (512: a model that works at full resolution, as a user's
parsing net might). Wall and CPU (process) seconds are both given; on a shared machine the
wall time depends on the other users' load.
"""

from __future__ import annotations

import argparse
import sys
import statistics
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_info, write_json  # noqa: E402


def _time(fn, repeats: int) -> dict:
    fn()  # warm-up
    walls, cpus = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return {"wall_median_s": statistics.median(walls), "wall_min_s": min(walls), "cpu_median_s": statistics.median(cpus)}


def main(argv: list[str] | None = None) -> dict:
    import torch

    from hairlib.preprocess import masks as M
    from hairlib.preprocess.segnet_config import SEGNET_PROFILES
    from hairlib.preprocess.segnet import SegNet

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=512, help="image width = height, pixels")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--profile", default="preview", choices=sorted(SEGNET_PROFILES))
    ap.add_argument("--model", type=Path, default=None, help="a trained segnet.pt (optional)")
    ap.add_argument("--onnx-input", type=int, default=512)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (args.size, args.size, 3), dtype=np.uint8)
    prof = SEGNET_PROFILES[args.profile]
    res: dict = {"size": args.size, "repeats": args.repeats, "profile": args.profile, "threads": args.threads}
    with tempfile.TemporaryDirectory() as tmp:
        model_path = args.model
        if model_path is None:
            torch.manual_seed(0)
            net = SegNet(prof.channels).eval()
            model_path = Path(tmp) / "segnet.pt"
            torch.save({"model": net.state_dict(), "channels": list(prof.channels), "input_size": prof.input_size},
                       model_path)
        learned = M.LearnedBackend(model_path)
        res["learned"] = {"input_size": learned.input_size, "weights": "trained" if args.model else "random",
                          **_time(lambda: M.postprocess_masks(*learned.predict(img, "000")), args.repeats)}
        for label, n in (("onnx_segnet_input", learned.input_size), ("onnx_full_input", args.onnx_input)):
            path = Path(tmp) / f"segnet_{n}.onnx"
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                torch.onnx.export(learned.model, torch.zeros(1, 3, n, n), str(path), dynamo=False,
                                  input_names=["x"], output_names=["logits"])
            be = M.OnnxBackend(M.OnnxMaskConfig(path, input_size=(n, n), mean=(0.5,) * 3, std=(0.25,) * 3,
                                                hair_class_ids=(2,), person_class_ids=(1,)))
            res[label] = {"input_size": n, **_time(lambda: M.postprocess_masks(*be.predict(img, "000")), args.repeats)}
    for k in ("learned", "onnx_segnet_input", "onnx_full_input"):
        r = res[k]
        print(f"{k:18s} input {r['input_size']:4d}: wall median {r['wall_median_s'] * 1e3:7.1f} ms "
              f"(min {r['wall_min_s'] * 1e3:.1f}), cpu {r['cpu_median_s'] * 1e3:.1f} ms per {args.size} px view")
    import onnxruntime

    res["machine"] = machine_info(torch=torch.__version__, onnxruntime=onnxruntime.__version__)
    return write_json(args.json, res)


if __name__ == "__main__":
    main()
