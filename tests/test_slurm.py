"""The SLURM profile for real: a one-node SLURM cluster on this machine (hairlib.pipeline.slurm, Debian
slurm-wlm + munge), a few cheap rules of the `test` profile run through snakemake-executor-plugin-slurm
with workflow/profiles/slurm, outputs compared with a local run, the cluster stopped. Skipped with a
reason where the packages cannot be installed or the daemons cannot start (not root, no apt)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))


def _scene_with_gt(root: Path) -> Path:
    """A tiny multiview scene (3 views, 64 px) with ground-truth strands, so the evaluation rules run."""
    from hairlib.geometry.rigs import intrinsics, look_at
    from hairlib.io.scene import write_scene
    from hairlib.io.scene_types import Camera
    from hairlib.io.strands import write_strands
    from hairlib.io.strandset import StrandSet

    K = intrinsics(64, 64, 30.0)
    cams, imgs, hair, bust = [], [], [], []
    rng = np.random.default_rng(0)
    for d in ((0, 0, 1), (1, 0, 0), (0, 0, -1)):
        R, t = look_at(0.6 * np.asarray(d, float), np.zeros(3))
        cams.append(Camera(K=K, R=R, t=t, width=64, height=64))
        imgs.append(rng.integers(0, 255, (64, 64, 3), dtype=np.uint8))
        m = np.zeros((64, 64))
        m[16:40, 16:48] = 1.0
        hair.append(m)
        b = np.zeros((64, 64))
        b[40:60, 20:44] = 1.0
        bust.append(b)
    write_scene(root, images=imgs, cameras=cams, hair_masks=hair, bust_masks=bust)
    roots = rng.normal(size=(300, 3))
    roots = 0.09 * roots / np.linalg.norm(roots, axis=1, keepdims=True)
    pts = np.concatenate([r + np.linspace(0, 1, 20)[:, None] * (0.3 * r + np.array([0, -0.02, 0])) for r in roots])
    (root / "gt").mkdir(exist_ok=True)
    write_strands(root / "gt" / "strands.hair", StrandSet(pts.astype(np.float32), np.full(300, 20)))
    return root


# three cheap jobs (import_scene, then masks and baseline side by side): each SLURM job also starts a
# Snakemake job step that parses the workflow, about a minute on a loaded 2-core machine
TARGETS = ["results/mv/masks", "results/mv/baselines/gt_offset/strands.hair"]


def _config(tmp: Path, scene: Path) -> None:
    cfg = {"profile": "test", "device": "cpu", "subjects": [{"id": "mv", "kind": "multiview", "path": str(scene)}],
           "evaluation": {"baselines": ["gt", "gt_offset"], "offset_mm": 2.5}}
    (tmp / "config.yaml").write_text(yaml.safe_dump(cfg))


def _run(workdir: Path, *args: str, env=None, timeout=1500) -> subprocess.CompletedProcess:
    cmd = [SNAKEMAKE, "--snakefile", str(REPO / "Snakefile"), "--directory", str(workdir), *args, *TARGETS]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=workdir, env=env)
    if p.returncode != 0:
        raise AssertionError(f"snakemake {' '.join(args)} failed ({p.returncode}):\n{p.stdout[-3000:]}\n{p.stderr[-6000:]}")
    return p


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    from hairlib.pipeline import slurm

    if os.geteuid() != 0:
        pytest.skip("a one-node SLURM cluster needs root (munged, slurmctld and slurmd run as root here)")
    reason = slurm.install_packages()
    if reason:
        pytest.skip(reason)
    root = tmp_path_factory.mktemp("slurm")
    try:
        slurm.up(root, install=False)
    except Exception as e:  # noqa: BLE001 - a machine where the daemons cannot start skips with the reason
        slurm.down(root)
        pytest.skip(f"SLURM daemons did not start: {e}")
    yield root
    slurm.down(root)


@pytest.mark.slow
def test_test_profile_through_slurm_matches_local(tmp_path: Path, cluster: Path) -> None:
    from hairlib.pipeline import slurm

    scene = _scene_with_gt(tmp_path / "scene")
    local, remote = tmp_path / "local", tmp_path / "slurm"
    for d in (local, remote):
        d.mkdir()
        _config(d, scene)
    _run(local, "--cores", "2")
    env = slurm.env(cluster)
    p = _run(remote, "--profile", str(REPO / "workflow/profiles/slurm"), "--slurm-status-command", "squeue",
             "--jobs", "4", "--max-threads", "2", "--slurm-init-seconds-before-status-checks", "1", env=env)
    out = p.stdout + p.stderr
    assert "has been submitted with SLURM jobid" in out, out[-2000:]
    # every job really went through SLURM: "Job N has been submitted with SLURM jobid M (log: .../rule_<rule>/...)"
    import re

    rules = set(re.findall(r"has been submitted with SLURM jobid \d+ \(log: \S*/slurm_logs/rule_(\w+)/", out))
    assert rules == {"import_scene", "masks", "baseline"}, (rules, out[-2000:])
    # same results as the local run
    for sub in ("masks/hair", "masks/bust"):
        fa = sorted(p.name for p in (local / "results/mv" / sub).iterdir())
        fb = sorted(p.name for p in (remote / "results/mv" / sub).iterdir())
        assert fa == fb and fa, sub
        for name in fa:
            assert (local / "results/mv" / sub / name).read_bytes() == (remote / "results/mv" / sub / name).read_bytes()
    rel = "results/mv/baselines/gt_offset/strands.hair"
    assert (local / rel).read_bytes() == (remote / rel).read_bytes()
