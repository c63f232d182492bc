"""The Snakemake workflow end to end on the `test` profile, and config validation."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))


def _run(workdir: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    cmd = [SNAKEMAKE, "--snakefile", str(REPO / "Snakefile"), "--directory", str(workdir), "--cores", "2", *args]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=workdir)
    if check and p.returncode != 0:
        raise AssertionError(f"snakemake failed ({p.returncode}):\n{p.stdout[-4000:]}\n{p.stderr[-4000:]}")
    return p


def _write_config(workdir: Path, cfg: dict) -> None:
    (workdir / "config.yaml").write_text(yaml.safe_dump(cfg))


#: the preprocessing, prior and evaluation targets (rule all adds Stage I, S, Stage II and the report,
#: whose end-to-end run is benchmarks/reports/e2e_test_profile/, too long for the suite's budget)
TARGETS = ("results/tables/strands.csv", "results/s1/orientation", "results/s1/head", "results/s1/masks",
           "results/prior/diffusion.pt")


@pytest.mark.slow
def test_workflow_test_profile_end_to_end(tmp_path: Path) -> None:
    cfg = {
        "profile": "test",
        "device": "cpu",
        "subjects": [{"id": "s1", "kind": "synthetic", "synthetic": {"style": "wavy", "length": "short", "seed": 5}}],
        "evaluation": {"baselines": ["gt", "gt_offset"], "offset_mm": 2.5},
    }
    _write_config(tmp_path, cfg)
    _run(tmp_path, *TARGETS)
    table = pd.read_csv(tmp_path / "results/tables/strands.csv")
    assert list(table.columns[:7]) == ["subject", "method", "d_mm", "a_deg", "precision", "recall", "fscore"]
    gt = table[table.method == "gt"].set_index("d_mm")
    off = table[table.method == "gt_offset"].set_index("d_mm")
    assert (gt[["precision", "recall", "fscore"]] > 99.99).all().all()
    # a rigid 2.5 mm move: every point's own moved copy is within 3 mm with the same tangent, so
    # 100 at 3 and 4 mm; at 2 mm only points that happen to lie near another, parallel strand count
    assert off.loc[2.0, "fscore"] < 99.0
    assert off.loc[3.0, "fscore"] > 99.99 and off.loc[4.0, "fscore"] > 99.99
    assert 0.0 < off["chamfer_mm"].iloc[0] <= 2.5 + 1e-3
    for rule in ("synthetic_subject", "orientation", "landmarks", "head", "masks", "strand_dataset", "strand_vae", "hairstyle_textures", "diffusion_prior", "baseline", "evaluate_strands", "tables"):
        assert any((tmp_path / "logs" / rule).iterdir()), rule
        assert any((tmp_path / "results" / "benchmarks" / rule).iterdir()), rule
    assert "2/20" in (tmp_path / "results/tables/strands.md").read_text()
    assert len(list((tmp_path / "results/s1/orientation").glob("*.npz"))) == 8
    fit = json.loads((tmp_path / "results/s1/head/fit.json").read_text())
    assert fit["mean_error_px"] < 5.0 and len(fit["views_used"]) >= 2

    # nothing to do on a second run
    p = _run(tmp_path, "-n", *TARGETS)
    assert "Nothing to be done" in p.stdout + p.stderr
    # a changed parameter reruns the evaluation of the offset baseline and what follows it
    cfg["evaluation"]["offset_mm"] = 5.0
    _write_config(tmp_path, cfg)
    p = _run(tmp_path, "-n", *TARGETS)
    out = p.stdout + p.stderr
    assert "rule baseline" in out and "rule synthetic_subject" not in out
    assert "gt_offset" in out


@pytest.mark.parametrize(
    "patch, key",
    [
        ({"profile": "fast"}, "profile"),
        ({"colour": "red"}, "colour"),
        ({"subjects": [{"id": "a", "kind": "synthetic", "synthetic": {"style": "frizzy"}}]}, "frizzy"),
        ({"subjects": [{"id": "a", "kind": "h3ds"}]}, "path"),
        ({"subjects": [{"id": "a", "kind": "h3ds", "path": "/no/such/folder"}]}, "/no/such/folder"),
        ({"subjects": [{"id": "a", "kind": "synthetic"}, {"id": "a", "kind": "synthetic"}]}, "duplicate"),
    ],
)
def test_bad_config_stops_before_any_job(tmp_path: Path, patch: dict, key: str) -> None:
    cfg = {"profile": "test", "subjects": [{"id": "s1", "kind": "synthetic"}]}
    cfg.update(patch)
    _write_config(tmp_path, cfg)
    p = _run(tmp_path, "-n", check=False)
    assert p.returncode != 0
    assert key in p.stdout + p.stderr
    assert not (tmp_path / "results").exists()


def test_dry_run_lists_the_dag(tmp_path: Path) -> None:
    _write_config(tmp_path, {"profile": "test", "subjects": [{"id": "s1", "kind": "synthetic"}]})
    out = _run(tmp_path, "-n").stdout
    for rule in ("synthetic_subject", "orientation", "landmarks", "head", "masks", "strand_dataset", "strand_vae", "hairstyle_textures", "diffusion_prior", "baseline", "evaluate_strands", "tables"):
        assert rule in out


def test_training_rules_take_their_threads_from_the_config(tmp_path: Path) -> None:
    """threads.<rule> (default 1; diffusion_prior all cores; capped at --cores), and a bad key stops before any job."""
    cfg = {"profile": "test", "subjects": [{"id": "s1", "kind": "synthetic"}], "threads": {"strand_vae": 2, "fine": 8}}
    _write_config(tmp_path, cfg)
    out = _run(tmp_path, "-n", "-p", "--forceall", "results/s1/fine/fine/strands.hair").stdout
    blocks = {b.split("\n", 1)[0].strip(): b for b in out.split("rule ")[1:]}

    def threads(rule: str) -> int:
        lines = [ln for ln in blocks[rule + ":"].splitlines() if ln.strip().startswith("threads:")]
        return int(lines[0].split(":")[1]) if lines else 1  # snakemake prints threads above 1 only

    assert threads("strand_vae") == 2 and threads("fine") == 2  # 8 capped at --cores 2
    assert threads("diffusion_prior") == 2 and threads("coarse") == 1  # all of --cores 2
    assert threads("orientation") == 1 and threads("head") == 1  # half of --cores 2
    cfg["threads"] = {"stage_two": 2}
    _write_config(tmp_path, cfg)
    p = _run(tmp_path, "-n", check=False)
    assert p.returncode != 0 and "stage_two" in p.stdout + p.stderr
