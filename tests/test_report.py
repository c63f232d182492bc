"""The run report on the `test` profile: a tiny workflow (synthetic subject, masks, orientation,
baselines, evaluation, tables, runtime) built, then `snakemake --report`, every listed item in it."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))


def workflow_with_report(workdir: Path) -> Path:
    """A Snakefile including the project's and, when the project's does not yet, report.smk."""
    main = (REPO / "Snakefile").read_text()
    lines = [f'include: "{REPO / "Snakefile"}"']
    if "report.smk" not in main:
        lines.append(f'include: "{REPO / "workflow/rules/report.smk"}"')
    path = workdir / "Snakefile"
    path.write_text("\n".join(lines) + "\n")
    return path


def run_snakemake(workdir: Path, *args: str, snakefile: Path | None = None, timeout: int = 900) -> subprocess.CompletedProcess:
    cmd = [SNAKEMAKE, "--snakefile", str(snakefile or workdir / "Snakefile"), "--directory", str(workdir),
           "--cores", "2", *args]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=workdir)
    if p.returncode != 0:
        raise AssertionError(f"snakemake {' '.join(args)} failed ({p.returncode}):\n{p.stdout[-3000:]}\n{p.stderr[-5000:]}")
    return p


def test_runtime_table_from_benchmark_files(tmp_path: Path) -> None:
    from hairlib.report.tables import runtime_table, write_plain

    header = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"
    for rule, job, s, rss in (("masks", "a", 1.5, 100.0), ("masks", "b", 2.5, 120.0), ("tables", "all", 0.5, 50.0)):
        (tmp_path / "b" / rule).mkdir(parents=True, exist_ok=True)
        (tmp_path / "b" / rule / f"{job}.tsv").write_text(header + f"{s}\t0:00:0{int(s)}\t{rss}\t1\t1\t1\t0\t0\t50.0\t{s / 2}\n")
    df = runtime_table(tmp_path / "b")
    assert list(df.rule) == ["masks", "masks", "tables"] and list(df.job) == ["a", "b", "all"]
    assert df.seconds.tolist() == [1.5, 2.5, 0.5] and df.max_rss_mb.tolist() == [100.0, 120.0, 50.0]
    write_plain(df, tmp_path / "r.csv", tmp_path / "r.md", tmp_path / "r.tex")
    assert "| masks | a | 1.50 |" in (tmp_path / "r.md").read_text()
    assert r"\textbf{max\_rss\_mb}" in (tmp_path / "r.tex").read_text()
    (tmp_path / "b" / "bad").mkdir()
    (tmp_path / "b" / "bad" / "x.tsv").write_text("a\tb\n1\t2\n")
    with pytest.raises(ValueError, match="x.tsv"):
        runtime_table(tmp_path / "b")


@pytest.mark.slow
def test_report_on_test_profile(tmp_path: Path) -> None:
    cfg = {"profile": "test", "device": "cpu",
           "subjects": [{"id": "s1", "kind": "synthetic", "synthetic": {"style": "curly", "length": "short", "seed": 2}}],
           "evaluation": {"baselines": ["gt", "gt_offset"], "offset_mm": 2.5}}
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    snakefile = workflow_with_report(tmp_path)
    items = ["results/report/s1/views.png", "results/report/s1/masks.png", "results/report/s1/orientation.png",
             "results/report/s1/strands_gt.png", "results/report/s1/strands_gt_offset.png",
             "results/report/tables/strands.html", "results/report/fscore_strands.png",
             "results/report/runtime.png", "results/report/tables/runtime.html"]
    # the runtime table waits for the metric tables only (common.smk: runtime_inputs), and the masks and
    # orientation jobs feed figures, not those tables here (GT baselines): Snakemake may order them after
    # it. Build the figures first so that the table has their benchmark files to read.
    run_snakemake(tmp_path, *[i for i in items if "runtime" not in i], snakefile=snakefile)
    run_snakemake(tmp_path, *items, snakefile=snakefile)
    for item in items:
        assert (tmp_path / item).stat().st_size > 300, item
    rt = pd.read_csv(tmp_path / "results/tables/runtime.csv")
    for rule in ("synthetic_subject", "orientation", "masks", "baseline", "evaluate_strands", "tables"):
        assert rule in set(rt.rule), rule
    assert (rt.seconds > 0).all() and (rt.max_rss_mb > 0).all()
    assert "| evaluate_strands | s1_gt |" in (tmp_path / "results/tables/runtime.md").read_text()
    assert "<td>gt_offset</td>" in (tmp_path / "results/report/tables/strands.html").read_text()
    # the figures are drawings, not blank canvases
    from hairlib.io.images import read_image

    img = read_image(tmp_path / "results/report/s1/strands_gt.png").astype(float)
    assert img.std() > 10.0

    p = run_snakemake(tmp_path, "--report", "report.html", *items, snakefile=snakefile)
    html = (tmp_path / "report.html").read_text(errors="replace")
    for item in items:
        assert Path(item).name in html, item
    captions = [(REPO / "workflow/report" / n).read_text().split("{{")[0].strip()[:30]
                for n in ("views.rst", "masks.rst", "orientation.rst", "strands.rst", "fscore.rst", "runtime.rst")]
    captions += ["Strand precision, recall and F-score", "Wall seconds, CPU seconds and peak resident memory"]
    for c in captions:
        assert c in html, c
    assert not re.search(r"coarse\.png|h3ds\.html|prior_curves\.png", html)  # stages not in this run are absent
