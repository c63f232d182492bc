"""The batch's own tables: the H3DS protocol (``h3ds``) and the runtime per rule and job (``runtime``).

Each is written as a tidy CSV plus Markdown and LaTeX renders (``results/tables/<name>.{csv,md,tex}``).
The strand tables (strands, ablation) use :mod:`hairlib.metrics.tables`; the coarse table is Stage I's.

Runtime: Snakemake writes one benchmark TSV per job (``benchmark:`` directive) at
``results/benchmarks/{rule}/{name}.tsv`` with columns ``s`` (wall seconds), ``h:m:s``, ``max_rss``
(peak resident memory, MB), ``max_vms``, ``max_uss``, ``max_pss``, ``io_in``, ``io_out``, ``mean_load``,
``cpu_time``. The job name is the file's stem: the subject, ``<subject>_<method>``, or a shared name
(``prior``, ``all``).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from os import PathLike
from pathlib import Path

import numpy as np
import pandas as pd

from hairlib.metrics.tables import _tex, to_markdown

_WHERE = "hairlib.report.tables"
RUNTIME_COLUMNS: tuple[str, ...] = ("rule", "job", "seconds", "cpu_seconds", "max_rss_mb", "mean_load")


def to_latex_plain(df: pd.DataFrame, digits: int = 2) -> str:
    """A plain ``tabular`` of a flat table: a header row, one row per record, floats with ``digits``."""
    spec = "".join("r" if pd.api.types.is_numeric_dtype(df[c]) else "l" for c in df.columns)
    lines = [r"\begin{tabular}{" + spec + "}", " & ".join(rf"\textbf{{{_tex(str(c))}}}" for c in df.columns) + r" \\",
             r"\hline"]
    for row in df.itertuples(index=False):
        cells = []
        for v in row:
            if isinstance(v, (float, np.floating)):
                cells.append("" if np.isnan(v) else f"{v:.{digits}f}")
            else:
                cells.append(_tex(str(v)))
        lines.append(" & ".join(cells) + r" \\")
    lines.append(r"\end{tabular}")
    return "\n".join(lines) + "\n"


def _md(df: pd.DataFrame, digits: int) -> str:
    show = df.copy()
    for c in show.columns:
        if pd.api.types.is_float_dtype(show[c]):
            show[c] = [("" if np.isnan(v) else f"{v:.{digits}f}") for v in show[c]]
    return to_markdown(show.set_index(list(show.columns[:1])))


def write_plain(df: pd.DataFrame, out_csv: str | PathLike, out_md: str | PathLike, out_tex: str | PathLike,
                digits: int = 2) -> pd.DataFrame:
    """Write ``df`` as CSV, Markdown and LaTeX, each atomically (a temporary sibling, then rename)."""
    for path, text in ((out_md, _md(df, digits)), (out_tex, to_latex_plain(df, digits))):
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.stem + ".tmp" + path.suffix)
        tmp.write_text(text)
        tmp.replace(path)
    out_csv = Path(out_csv)
    tmp = out_csv.with_name(out_csv.stem + ".tmp" + out_csv.suffix)
    df.to_csv(tmp, index=False, float_format="%.4f")
    tmp.replace(out_csv)
    return df


def h3ds_table(csv_paths: Iterable[str | PathLike]) -> pd.DataFrame:
    """Concatenate the per-subject H3DS CSVs (``hairlib.metrics.h3ds.TIDY_COLUMNS``), sorted by subject,
    method and region. Raises ValueError naming a file with other columns, or when none are given."""
    from hairlib.metrics.h3ds import TIDY_COLUMNS

    frames = []
    for p in csv_paths:
        df = pd.read_csv(p, dtype={"subject": str, "method": str, "region": str})
        if list(df.columns) != list(TIDY_COLUMNS):
            raise ValueError(f"{_WHERE}: {p}: columns {list(df.columns)} are not {list(TIDY_COLUMNS)}")
        frames.append(df)
    if not frames:
        raise ValueError(f"{_WHERE}: h3ds_table got no CSV paths")
    out = pd.concat(frames, ignore_index=True)
    return out.sort_values(["subject", "method", "region"], kind="stable").reset_index(drop=True)


def read_benchmark(path: str | PathLike) -> dict:
    """One Snakemake benchmark TSV -> the mean of its rows (repeats) as a dict of RUNTIME_COLUMNS values."""
    path = Path(path)
    df = pd.read_csv(path, sep="\t")
    for col in ("s", "max_rss"):
        if col not in df.columns:
            raise ValueError(f"{path}: not a Snakemake benchmark file (no column {col!r}; columns {list(df.columns)})")
    if df.empty:
        raise ValueError(f"{path}: no rows")
    num = lambda c: float(pd.to_numeric(df[c], errors="coerce").mean()) if c in df else float("nan")  # noqa: E731
    return {"rule": path.parent.name, "job": path.stem, "seconds": num("s"), "cpu_seconds": num("cpu_time"),
            "max_rss_mb": num("max_rss"), "mean_load": num("mean_load")}


def runtime_table(bench_dir: str | PathLike, rules: Sequence[str] | None = None) -> pd.DataFrame:
    """The runtime table from every ``bench_dir/{rule}/{job}.tsv`` (``rules``: only those rules).

    Returns:
        RUNTIME_COLUMNS, one row per job, sorted by rule and job; seconds are wall time, max_rss_mb the
        peak resident memory. Raises ValueError when there is no benchmark file.
    """
    root = Path(bench_dir)
    files = sorted(root.glob("*/*.tsv"))
    if rules is not None:
        files = [f for f in files if f.parent.name in set(rules)]
    if not files:
        raise ValueError(f"{root}: no Snakemake benchmark files ({root}/<rule>/<job>.tsv)")
    df = pd.DataFrame([read_benchmark(f) for f in files], columns=list(RUNTIME_COLUMNS))
    return df.sort_values(["rule", "job"], kind="stable").reset_index(drop=True)
