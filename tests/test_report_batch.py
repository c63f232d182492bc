"""Batch runs: one failing subject does not stop the others and is named with its log; every job's
log starts with its resolved config and ends with its timings; a config mixing the four subject
kinds plans (dry run) with the report layer included; `snakemake --summary` works."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

from hairlib.pipeline.batch import parse_failures

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))

TINY = '''
SUBJECTS = ["good1", "bad", "good2"]

rule all:
    input: expand("out/{s}.txt", s=SUBJECTS)

rule step:
    output: "out/{subject}.txt"
    log: "logs/step/{subject}.log"
    params: settings=lambda wc: {"size": 3, "subject": wc.subject}, code="x"
    threads: 1
    resources: mem_mb=100, runtime=1
    script: "step.py"
'''
STEP = '''
from hairlib.pipeline.common import setup_logging
import logging
setup_logging(snakemake.log[0])
logging.getLogger("hairlib").info("working on %s", snakemake.wildcards.subject)
if snakemake.wildcards.subject == "bad":
    raise ValueError("config key 'subjects[bad].path': broken on purpose")
open(snakemake.output[0], "w").write("ok\\n")
'''


def test_keep_going_names_the_failed_subject_and_its_log(tmp_path: Path) -> None:
    (tmp_path / "Snakefile").write_text(TINY)
    (tmp_path / "step.py").write_text(STEP)
    cmd = [sys.executable, "-m", "hairlib.pipeline.batch", SNAKEMAKE, "--keep-going", "--cores", "1",
           "--snakefile", str(tmp_path / "Snakefile"), "--directory", str(tmp_path)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert p.returncode != 0
    assert (tmp_path / "out/good1.txt").is_file() and (tmp_path / "out/good2.txt").is_file()
    assert not (tmp_path / "out/bad.txt").exists()
    assert "subject bad: rule step" in p.stderr and "logs/step/bad.log" in p.stderr, p.stderr[-3000:]
    assert "broken on purpose" in p.stderr  # the log's tail is printed
    assert "failed subjects: bad" in p.stderr and "good1" not in p.stderr.split("job(s) failed:")[1]
    # each job's log: resolved config first, timings last
    lines = (tmp_path / "logs/step/good1.log").read_text().strip().splitlines()
    assert "job step {'subject': 'good1'}" in lines[0] and "resources=" in lines[0]
    assert 'resolved config: {"settings": {"size": 3, "subject": "good1"}}' in lines[1]
    assert "timings of step:" in lines[-1] and "s wall" in lines[-1] and "peak memory" in lines[-1]


def test_parse_failures_reads_snakemake_error_blocks() -> None:
    out = """rule masks:
    input: results/a/scene
    output: results/a/masks
    log: logs/masks/a.log
    jobid: 4
    wildcards: subject=a
    resources: mem_mb=2000

Error in rule masks:
    message: None
    jobid: 4
    input: results/a/scene
    output: results/a/masks
    log: logs/masks/a.log (check log file(s) for error details)

Error in rule evaluate_strands:
    jobid: 7
    log: logs/evaluate_strands/b_gt.log (check log file(s) for error details)
    wildcards: subject=b, method=gt
"""
    jobs = parse_failures(out)
    assert [(j.rule, j.subject, j.logs) for j in jobs] == [
        ("masks", "a", ["logs/masks/a.log"]), ("evaluate_strands", "b", ["logs/evaluate_strands/b_gt.log"])]
    assert jobs[1].wildcards == {"subject": "b", "method": "gt"}


def _tiny_inputs(root: Path) -> dict[str, Path]:
    """A multiview scene folder, an H3DS folder and a folder of video frames, tiny and blank."""
    from hairlib.geometry.rigs import intrinsics, look_at
    from hairlib.io.h3ds import write_h3ds
    from hairlib.io.images import write_image
    from hairlib.io.scene import write_scene
    from hairlib.io.scene_types import Camera
    import trimesh

    K = intrinsics(64, 64, 30.0)
    cams, imgs, masks = [], [], []
    for d in ((0, 0, 1), (1, 0, 0), (0, 0, -1)):
        R, t = look_at(np.asarray(d, float), np.zeros(3))
        cams.append(Camera(K=K, R=R, t=t, width=64, height=64))
        imgs.append(np.full((64, 64, 3), 100, np.uint8))
        m = np.zeros((64, 64))
        m[20:44, 20:44] = 1.0
        masks.append(m)
    write_scene(root / "mv", images=imgs, cameras=cams, hair_masks=masks, bust_masks=masks)
    s = trimesh.creation.icosphere(2, 0.1)
    write_h3ds(root / "h3", imgs, cams, np.asarray(s.vertices), np.asarray(s.faces), {"nose_tip": 0},
               {"face": np.arange(10)}, masks)
    (root / "frames").mkdir()
    for i in range(3):
        write_image(root / "frames" / f"{i:04d}.png", imgs[0])
    return {"mv": root / "mv", "h3": root / "h3", "frames": root / "frames"}


def test_mixed_kinds_dry_run_and_summary(tmp_path: Path) -> None:
    from test_report import workflow_with_report

    paths = _tiny_inputs(tmp_path / "in")
    cfg = {"profile": "test", "device": "cpu",
           "subjects": [{"id": "syn", "kind": "synthetic", "synthetic": {"style": "straight", "seed": 1}},
                        {"id": "mv", "kind": "multiview", "path": str(paths["mv"])},
                        {"id": "h3", "kind": "h3ds", "path": str(paths["h3"])},
                        {"id": "vid", "kind": "video", "path": str(paths["frames"])}]}
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    snakefile = workflow_with_report(tmp_path)
    base = [SNAKEMAKE, "--snakefile", str(snakefile), "--directory", str(tmp_path), "--cores", "2"]
    targets = [f"results/{s}/masks" for s in ("syn", "mv", "h3", "vid")] + \
              [f"results/report/{s}/views.png" for s in ("syn", "mv", "h3", "vid")] + \
              ["results/tables/h3ds.csv", "results/report/h3/coarse.png"]  # the H3DS protocol on Stage I
    p = subprocess.run(base + ["-n", *targets], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    out = p.stdout + p.stderr
    assert p.returncode == 0, out[-4000:]
    for rule, sid in (("synthetic_subject", "syn"), ("import_scene", "mv"), ("import_scene", "h3"),
                      ("frames", "vid"), ("colmap", "vid"), ("coarse", "h3"), ("h3ds_eval", "h3"),
                      ("h3ds_table", None), ("report_coarse", "h3")):
        assert f"rule {rule}:" in out, rule
    for sid in ("syn", "mv", "h3", "vid"):
        assert f"results/report/{sid}/views.png" in out
    s = subprocess.run(base + ["--summary", *targets], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert s.returncode == 0, (s.stdout + s.stderr)[-3000:]
    assert "output_file" in s.stdout and "results/report/mv/views.png" in s.stdout and "missing" in s.stdout
