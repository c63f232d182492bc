"""Reruns are exact: editing one file of a stage's code changes the code fingerprint (the rule
param ``code=entry_hash(...)``) of exactly the rules that run that code, and a changed config
value reruns exactly the jobs whose params it reaches (Snakemake's default rerun triggers).

The fingerprints are computed on a scratch copy of the source tree (``hairlib.provenance`` loaded
from the copy hashes the copy), before and after an edit. The expected sets are checked for the
rules of the stages that exist before Stage I (rule files scene, preprocess, prior, evaluate);
rules of later stages are reported but their sets are their own tests' business.
"""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))
RULE_FILES = ("scene", "preprocess", "prior", "evaluate")


def rule_entries(rule_files=RULE_FILES) -> dict[str, str]:
    """rule name -> the entry of its ``code=entry_hash("...")`` param, read from the rule files."""
    out = {}
    for name in rule_files:
        text = (REPO / "workflow" / "rules" / f"{name}.smk").read_text()
        for block in re.split(r"\n(?=rule )", text):
            m = re.match(r"rule (\w+):", block)
            c = re.search(r'code=entry_hash\("([^"]+)"\)', block)
            if m and c:
                out[m.group(1)] = c.group(1)
    return out


def _provenance(src_root: Path, tag: str):
    """``hairlib.provenance`` loaded from the scratch tree ``src_root/hairlib`` (hashes that tree)."""
    spec = importlib.util.spec_from_file_location(f"_scratch_provenance_{tag}", src_root / "hairlib" / "provenance.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _fingerprints(src_root: Path, tag: str, entries: dict[str, str]) -> dict[str, str]:
    prov = _provenance(src_root, tag)
    return {rule: prov.entry_hash(e) for rule, e in entries.items()}


#: edited file -> the rules (of RULE_FILES) that must rerun
EXPECTED = {
    "metrics/strands.py": {"evaluate_strands", "tables"},  # tables reads its column list
    "preprocess/segnet.py": {"segnet", "masks"},
    "head/fit.py": {"head"},
    # segnet trains on rendered synthetic subjects; colmap reads a synthetic video's truth through
    # hairlib.synth.video (preprocess.normalise); strand_vae loads its data through prior.dataset,
    # the module that also grows the procedural hairstyles
    "synth/hairstyle.py": {"synthetic_subject", "synthetic_video", "strand_dataset", "hairstyle_textures",
                           "segnet", "masks", "colmap", "strand_vae"},
    "prior/vae.py": {"strand_vae", "hairstyle_textures", "diffusion_prior"},
}


@pytest.fixture(scope="module")
def scratch_src(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("src")
    shutil.copytree(REPO / "src" / "hairlib", root / "hairlib", ignore=shutil.ignore_patterns("__pycache__"))
    return root


@pytest.mark.parametrize("edited", sorted(EXPECTED))
def test_code_edit_reruns_exactly_the_dependent_rules(scratch_src, tmp_path, edited):
    entries = rule_entries()
    assert {"synthetic_subject", "orientation", "head", "masks", "segnet", "strand_vae", "evaluate_strands",
            "tables"} <= set(entries)
    src = tmp_path / "src"
    shutil.copytree(scratch_src / "hairlib", src / "hairlib")
    before = _fingerprints(src, f"a{abs(hash(edited))}", entries)
    f = src / "hairlib" / edited
    f.write_text(f.read_text() + "\n\ndef _scratch_edit() -> int:\n    return 1\n")
    after = _fingerprints(src, f"b{abs(hash(edited))}", entries)
    changed = {r for r in entries if before[r] != after[r]}
    assert changed == EXPECTED[edited], f"editing {edited}: reran {sorted(changed)}"


def test_fingerprints_ignore_an_unrelated_module(scratch_src, tmp_path):
    """A new module nothing imports changes no rule's fingerprint (and the copy hashes like the repo)."""
    entries = rule_entries()
    src = tmp_path / "src"
    shutil.copytree(scratch_src / "hairlib", src / "hairlib")
    before = _fingerprints(src, "c0", entries)
    from hairlib.provenance import entry_hash

    assert before == {r: entry_hash(e) for r, e in entries.items()}
    (src / "hairlib" / "unrelated_scratch.py").write_text("X = 1\n")
    assert _fingerprints(src, "c1", entries) == before


# ------------------------------------------------------------------ end to end, real Snakemake
def _tiny_scene(root: Path) -> Path:
    """A 2-view multiview scene folder with ground-truth strands (no rendering: grey images)."""
    from hairlib.io.scene import write_scene
    from hairlib.io.scene_types import Camera
    from hairlib.io.strands import write_strands
    from hairlib.io.strandset import StrandSet

    K = np.array([[80.0, 0, 31.5], [0, 80.0, 31.5], [0, 0, 1]])
    cams = []
    for a in (0.0, np.pi / 2):
        R = np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]])
        cams.append(Camera(K=K, R=R, t=np.array([0.0, 0.0, 0.6]), width=64, height=64))
    imgs = [np.full((64, 64, 3), 128, np.uint8) for _ in cams]
    write_scene(root, images=imgs, cameras=cams, scale_mat=np.diag([0.2, 0.2, 0.2, 1.0]))
    rng = np.random.default_rng(0)
    n, L = 200, 20
    roots = rng.normal(0, 0.05, (n, 1, 3))
    pts = roots + np.linspace(0, 0.1, L)[None, :, None] * np.array([0.0, 1.0, 0.2])
    (root / "gt").mkdir(exist_ok=True)
    write_strands(root / "gt" / "strands.hair", StrandSet.from_array(pts.astype(np.float32)))
    return root


def _snakemake(work: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = [SNAKEMAKE, "--snakefile", str(work / "Snakefile"), "--directory", str(work), "--cores", "1", *args]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=work)
    if p.returncode != 0:
        raise AssertionError(f"snakemake {' '.join(args)} failed ({p.returncode}):\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
    return p


def _planned_jobs(work: Path, cfg: str) -> list[tuple[str, str]]:
    """(rule, wildcards) of every job a dry run would run."""
    out = _snakemake(work, "-n", "results/tables/strands.csv", "--configfile", cfg).stdout  # targets first
    jobs, rule = [], None
    for line in out.splitlines():
        m = re.match(r"^(?:localrule|rule) (\w+):", line.strip())
        if m:
            rule = m.group(1)
        m = re.match(r"^\s*wildcards: (.*)$", line)
        if m and rule:
            jobs.append((rule, m.group(1).strip()))
            rule = None
        elif line.strip().startswith("jobid:") and rule == "tables":
            jobs.append((rule, ""))
            rule = None
    return sorted(jobs)


@pytest.mark.slow
def test_changed_param_reruns_only_its_jobs(tmp_path):
    """After a real run of the cheap evaluation rules on a tiny scene, a changed
    ``evaluation.offset_mm`` reruns the gt_offset baseline, its evaluation and the table, nothing else;
    the unchanged config plans no job."""
    work = tmp_path / "wf"
    work.mkdir()
    shutil.copy2(REPO / "Snakefile", work / "Snakefile")
    shutil.copytree(REPO / "workflow", work / "workflow", ignore=shutil.ignore_patterns("__pycache__"))
    scene = _tiny_scene(tmp_path / "scene_in")
    cfg = {"profile": "test", "device": "cpu",
           "subjects": [{"id": "s1", "kind": "multiview", "path": str(scene)}],
           "evaluation": {"baselines": ["gt", "gt_offset"], "offset_mm": 2.5}}
    (work / "a.yaml").write_text(yaml.safe_dump(cfg))
    (work / "config.yaml").write_text(yaml.safe_dump(cfg))  # the Snakefile's own configfile
    cfg["evaluation"]["offset_mm"] = 3.0
    (work / "b.yaml").write_text(yaml.safe_dump(cfg))
    _snakemake(work, "results/tables/strands.csv", "--configfile", "a.yaml")
    assert (work / "results" / "tables" / "strands.csv").is_file()
    assert _planned_jobs(work, "a.yaml") == []
    assert _planned_jobs(work, "b.yaml") == sorted([("baseline", "subject=s1, method=gt_offset"),
                                                    ("evaluate_strands", "subject=s1, method=gt_offset"),
                                                    ("tables", "")])
