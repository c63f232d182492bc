"""Stage I benchmark (issue #13): rays per second forward + backward per backend, and the time a
training run takes to reach each held-out mask-IoU threshold, on a preprocessed synthetic subject.

    .venv/bin/python benchmarks/bench_coarse.py --subject-dir <dir with scene/ masks/ orientation/ head/> \
        [--profile preview] [--backends grid,mlp] [--speed-steps 5] [--iou-every 100] [--threads 1]

The subject folder is what the workflow writes under results/<subject>/ (or the same layout built by
hand: ``hairlib synth`` + the entry functions of hairlib.pipeline.preprocess). Part 1 times
``--speed-steps`` optimisation steps of each backend at the profile's ray batch (after one warm-up
step). Part 2 trains the profile's default backend to the end, rendering the held-out views every
``--iou-every`` steps (render time excluded from the training clock), and reports when hair IoU
reached 0.5 / 0.7 / 0.8 / 0.9 and bust IoU 0.5 / 0.7 / 0.9 / 0.95, then exports and reports the final
figures. Writes ``coarse_bench_<profile>.{json,md}`` (and the final held-out renders) to ``--out``
(default benchmarks/reports/).
The machine is shared: the 1-minute load average is recorded at the start and the end.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
from _report import machine_info, write_json  # noqa: E402

HAIR_T = (0.5, 0.7, 0.8, 0.9)
BUST_T = (0.5, 0.7, 0.9, 0.95)


def speed(data, cfg, backend: str, steps: int, device) -> dict:
    from hairlib.coarse.trainer import CoarseTrainer

    c = replace(cfg, backend=backend, iterations=10 ** 6, checkpoint_every=10 ** 6)
    with tempfile.TemporaryDirectory() as td:
        tr = CoarseTrainer(data, c, td, device)
        tr.train_step()
        t0, p0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            tr.train_step()
        wall, cpu = time.perf_counter() - t0, time.process_time() - p0
    return {"backend": backend, "steps": steps, "rays_per_step": c.rays_per_step,
            "samples_per_ray": c.n_samples + c.n_importance, "s_per_step": wall / steps,
            "rays_per_s": c.rays_per_step * steps / wall, "cpu_s_per_step": cpu / steps,
            "grid_res": c.grid_res[0] if backend == "grid" else None}


def time_to_iou(data, cfg, every: int, device, out_dir: Path) -> dict:
    from hairlib.coarse.export import export_fields, validation
    from hairlib.coarse.trainer import CoarseTrainer

    tr = CoarseTrainer(data, replace(cfg, log_every=every), out_dir / "run", device)
    points, reached = [], {}
    t_val = c_val = 0.0
    t0, c0 = time.perf_counter(), time.process_time()

    def on_log(step: int) -> None:
        nonlocal t_val, c_val
        t1, c1 = time.perf_counter(), time.process_time()
        t_train, c_train = t1 - t0 - t_val, c1 - c0 - c_val
        v = validation(tr.fields, data, cfg, None)
        t_val += time.perf_counter() - t1
        c_val += time.process_time() - c1
        points.append({"step": step, "train_s": round(t_train, 1), "train_cpu_s": round(c_train, 1),
                       "hair_iou": round(v["hair_iou"], 4), "bust_iou": round(v["bust_iou"], 4)})
        for name, ts, key in (("hair", HAIR_T, "hair_iou"), ("bust", BUST_T, "bust_iou")):
            for t in ts:
                if v[key] >= t and f"{name}>={t}" not in reached:
                    reached[f"{name}>={t}"] = {"step": step, "train_s": round(t_train, 1),
                                               "train_cpu_s": round(c_train, 1)}
        print(f"bench_coarse: step {step}: hair IoU {v['hair_iou']:.3f}, bust IoU {v['bust_iou']:.3f}, "
              f"train {t_train:.0f} s", flush=True)

    tr.train(on_log=on_log)
    train_s = time.perf_counter() - t0 - t_val
    train_cpu_s = time.process_time() - c0 - c_val
    t1 = time.perf_counter()
    export_fields(tr.fields, data, cfg, out_dir)
    final = validation(tr.fields, data, cfg, out_dir)
    return {"train_s": round(train_s, 1), "train_cpu_s": round(train_cpu_s, 1), "export_and_render_s": round(time.perf_counter() - t1, 1),
            "curve": points, "reached": reached, "final": final, "steps": tr.step}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--subject-dir", type=Path, required=True)
    ap.add_argument("--profile", default="preview", choices=["test", "preview", "paper"])
    ap.add_argument("--backends", default="grid,mlp")
    ap.add_argument("--speed-steps", type=int, default=5)
    ap.add_argument("--iou-every", type=int, default=100)
    ap.add_argument("--no-train", action="store_true", help="only the speed part")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--overrides", default="{}", help="JSON CoarseConfig overrides")
    ap.add_argument("--out", type=Path, default=ROOT / "reports")
    args = ap.parse_args(argv)

    from hairlib.coarse.data import load_coarse_data
    from hairlib.device import configure_torch
    from hairlib.profiles import stage_config

    device = configure_torch("auto", args.threads)
    cfg = stage_config("coarse", args.profile, json.loads(args.overrides), "bench_coarse")
    sd = args.subject_dir
    load0 = os.getloadavg()[0]
    data = load_coarse_data(sd / "scene", sd / "masks", sd / "orientation", sd / "head", cfg, device)
    report = {"command": "benchmarks/bench_coarse.py " + " ".join(argv if argv is not None else sys.argv[1:]),
              "subject": sd.name, "profile": args.profile, "device": str(device), "threads": args.threads,
              "views": {"train": [data.names[i] for i in data.train], "val": [data.names[i] for i in data.val]},
              "image_size": list(data.rgb.shape[1:3]), "speed": []}
    for b in [s for s in args.backends.split(",") if s]:
        r = speed(data, cfg, b, args.speed_steps, device)
        print(f"bench_coarse: {b}: {r['rays_per_s']:.0f} rays/s fwd+bwd ({r['s_per_step']:.2f} s per step of "
              f"{r['rays_per_step']} rays)", flush=True)
        report["speed"].append(r)
    if not args.no_train:
        with tempfile.TemporaryDirectory(prefix="bench_coarse_") as td:
            report["training"] = time_to_iou(data, cfg, args.iou_every, device, Path(td))
            renders = args.out / f"coarse_bench_{args.profile}_renders"
            renders.mkdir(parents=True, exist_ok=True)
            for p in (Path(td) / "renders").glob("*.png"):
                (renders / p.name).write_bytes(p.read_bytes())
    report["machine"] = machine_info(torch=torch.__version__, load_avg_1min_end=os.getloadavg()[0],
                                     load_avg_1min_start=load0)
    name = f"coarse_bench_{args.profile}"
    write_json(args.out / f"{name}.json", report)
    (args.out / f"{name}.md").write_text(markdown(report))
    return report


def markdown(r: dict) -> str:
    m = r["machine"]
    lines = [f"# Stage I benchmark ({r['profile']} profile, subject {r['subject']})", "",
             f"Command: `.venv/bin/python {r['command']}`", "",
             f"Machine: {m['cpus']} CPUs, {m['platform']}, torch {m['torch']}, {r['threads']} torch thread(s), "
             f"device {r['device']}; 1-minute load average {m['load_avg_1min_start']:.1f} at the start and "
             f"{m['load_avg_1min_end']:.1f} at the end (the machine is shared: timings are noisy).", "",
             f"Images {r['image_size'][1]} x {r['image_size'][0]}; training views {', '.join(r['views']['train'])}; "
             f"held out {', '.join(r['views']['val']) or 'none'}.", "",
             "## Rays per second, forward + backward", "",
             "| backend | rays/step | samples/ray | s/step (wall) | rays/s (wall) | CPU s/step | rays per CPU s |",
             "|---|---|---|---|---|---|---|"]
    for s in r["speed"]:
        lines.append(f"| {s['backend']} | {s['rays_per_step']} | {s['samples_per_ray']} | {s['s_per_step']:.2f} | "
                     f"{s['rays_per_s']:.0f} | {s['cpu_s_per_step']:.2f} | "
                     f"{s['rays_per_step'] / max(s['cpu_s_per_step'], 1e-9):.0f} |")
    t = r.get("training")
    if t:
        f = t["final"]
        lines += ["", f"## Training ({t['steps']} steps, {t['train_s']:.0f} s of training wall clock"
                      f"{', %.0f s CPU' % t['train_cpu_s'] if 'train_cpu_s' in t else ''}, "
                      f"{t['export_and_render_s']:.0f} s export and renders)", "",
                  f"Final held-out IoU: hair {f['hair_iou']:.3f}, bust {f['bust_iou']:.3f}, person "
                  f"{f['person_iou']:.3f} ({f['on']}); per view: " +
                  ", ".join(f"{k}: hair {v['hair_iou']:.3f} / bust {v['bust_iou']:.3f}" for k, v in f["views"].items()),
                  "", "Time to each held-out IoU threshold (training seconds, step; '-' = not reached):", "",
                  "| threshold | step | train s (wall) | train s (CPU of this process) |", "|---|---|---|---|"]
        for name, ts in (("hair", HAIR_T), ("bust", BUST_T)):
            for th in ts:
                hit = t["reached"].get(f"{name}>={th}") or {}
                lines.append(f"| {name} >= {th} | {hit.get('step', '-')} | {hit.get('train_s', '-')} | "
                             f"{hit.get('train_cpu_s', '-')} |")
        lines += ["", "| step | train s (wall) | train s (CPU) | hair IoU | bust IoU |", "|---|---|---|---|---|"]
        lines += [f"| {p['step']} | {p['train_s']} | {p.get('train_cpu_s', '-')} | {p['hair_iou']:.3f} | "
                  f"{p['bust_iou']:.3f} |" for p in t["curve"]]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
