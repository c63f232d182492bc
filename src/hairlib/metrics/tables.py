"""Tables across subjects and methods: collect tidy CSVs, the paper's Table 1 layout, Markdown, LaTeX.

The tidy CSV (one per subject and method, written from ``evaluate_strands``) has the columns of
``hairlib.metrics.strands.TIDY_COLUMNS`` in that order. ``paper_table`` pivots it into the layout
of the paper's Table 1: one row per method (per subject and method when ``average_subjects`` is
False), columns Precision / Recall / F-score x thresholds labelled ``"d/a"`` (mm / degrees).
"""

from __future__ import annotations

from collections.abc import Iterable
from os import PathLike
from pathlib import Path

import numpy as np
import pandas as pd

from hairlib.metrics.strands import TIDY_COLUMNS

_WHERE = "hairlib.metrics.tables"
METRICS: tuple[tuple[str, str], ...] = (("precision", "Precision"), ("recall", "Recall"), ("fscore", "F-score"))


def collect(csv_paths: Iterable[str | PathLike]) -> pd.DataFrame:
    """Concatenate tidy metric CSVs.

    Args:
        csv_paths: files written from ``evaluate_strands`` tables.
    Returns:
        One DataFrame with columns ``TIDY_COLUMNS``, stably sorted by subject, method, d_mm.
    Raises:
        ValueError naming the file when a file has other columns or no rows, or when none are given.
    """
    frames = []
    for path in csv_paths:
        df = pd.read_csv(path, dtype={"subject": str, "method": str})
        if list(df.columns) != list(TIDY_COLUMNS):
            missing = [c for c in TIDY_COLUMNS if c not in df.columns]
            extra = [c for c in df.columns if c not in TIDY_COLUMNS]
            raise ValueError(f"{_WHERE}: {path}: columns {list(df.columns)} are not {list(TIDY_COLUMNS)} "
                             f"(missing {missing}, unexpected {extra})")
        if df.empty:
            raise ValueError(f"{_WHERE}: {path}: no rows")
        frames.append(df)
    if not frames:
        raise ValueError(f"{_WHERE}: collect got no CSV paths")
    out = pd.concat(frames, ignore_index=True)
    return out.sort_values(["subject", "method", "d_mm"], kind="stable").reset_index(drop=True)


def threshold_label(d_mm: float, a_deg: float) -> str:
    """``(2.0, 20.0) -> "2/20"`` as in the paper's header (mm / degrees)."""
    return f"{d_mm:g}/{a_deg:g}"


def paper_table(df: pd.DataFrame, average_subjects: bool = False) -> pd.DataFrame:
    """The paper's Table 1 layout from a tidy table.

    Args:
        df: tidy table (``TIDY_COLUMNS``), e.g. from ``collect``.
        average_subjects: False: rows indexed by (subject, method); True: rows by method, each
            value the mean over subjects.
    Returns:
        Columns a MultiIndex (metric in Precision, Recall, F-score; threshold label ``"2/20"``),
        thresholds in increasing (d, a) order; rows in order of first appearance; percent.
    """
    missing = [c for c in TIDY_COLUMNS if c not in df.columns]
    if missing:
        raise ValueError(f"{_WHERE}: paper_table needs the tidy columns, missing {missing}")
    if df.empty:
        raise ValueError(f"{_WHERE}: paper_table got an empty table")
    work = df.copy()
    work["subject"], work["method"] = work["subject"].astype(str), work["method"].astype(str)
    work["threshold"] = [threshold_label(d, a) for d, a in zip(work["d_mm"], work["a_deg"])]
    order = work[["d_mm", "a_deg", "threshold"]].drop_duplicates().sort_values(["d_mm", "a_deg"], kind="stable")
    labels = list(dict.fromkeys(order["threshold"]))
    keys = ["method"] if average_subjects else ["subject", "method"]
    rows = list(dict.fromkeys(map(tuple, work[keys].to_numpy())))
    grouped = work.groupby(keys + ["threshold"], sort=False)[[m for m, _ in METRICS]].mean()
    columns = pd.MultiIndex.from_product([[name for _, name in METRICS], labels], names=["metric", "threshold"])
    index = pd.Index([r[0] for r in rows], name="method") if average_subjects else \
        pd.MultiIndex.from_tuples(rows, names=keys)
    out = pd.DataFrame(np.nan, index=index, columns=columns)
    for key, row in grouped.iterrows():
        *rk, label = key
        rk = rk[0] if average_subjects else tuple(rk)
        for metric, name in METRICS:
            out.loc[rk, (name, label)] = row[metric]
    return out


def _as_paper(df: pd.DataFrame) -> pd.DataFrame:
    return paper_table(df) if "fscore" in df.columns else df


def _fmt(value: object) -> str:
    if isinstance(value, (float, np.floating)):
        return "" if np.isnan(value) else f"{value:.1f}"
    return str(value)


def _flat(df: pd.DataFrame) -> tuple[list[str], list[list[str]], list[str]]:
    """Header names, cell strings and the index names of a (paper or plain) table."""
    index_names = [n if n is not None else "" for n in df.index.names]
    cols = [" ".join(str(p) for p in c) if isinstance(c, tuple) else str(c) for c in df.columns]
    body = []
    for key, row in zip(df.index, df.itertuples(index=False)):
        key = key if isinstance(key, tuple) else (key,)
        body.append([str(k) for k in key] + [_fmt(v) for v in row])
    return index_names + cols, body, index_names


def to_markdown(df: pd.DataFrame) -> str:
    """A GitHub Markdown table (no ``tabulate`` needed); a tidy table is pivoted with ``paper_table``.

    Floats are written with one decimal; index levels become the leading columns.
    """
    header, body, index_names = _flat(_as_paper(df))
    esc = lambda s: s.replace("|", "\\|")  # noqa: E731
    align = [":--"] * len(index_names) + ["--:"] * (len(header) - len(index_names))
    lines = ["| " + " | ".join(esc(h) for h in header) + " |", "| " + " | ".join(align) + " |"]
    lines += ["| " + " | ".join(esc(c) for c in row) + " |" for row in body]
    return "\n".join(lines) + "\n"


_LATEX_SPECIAL = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#",
                  "_": r"\_", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}


def _tex(s: str) -> str:
    return "".join(_LATEX_SPECIAL.get(ch, ch) for ch in s)


def to_latex(df: pd.DataFrame) -> str:
    """A plain ``tabular`` in the paper's Table 1 style (no booktabs).

    A header row of thresholds ("2 / 20"), a row of metric names over each block, one row per
    (subject,) method, values with one decimal; the best (largest) value of each column, within
    each subject when rows are per subject, is set in ``\\textbf``.
    """
    table = _as_paper(df)
    if not isinstance(table.columns, pd.MultiIndex) or table.columns.nlevels != 2:
        raise ValueError(f"{_WHERE}: to_latex needs the paper_table layout (metric x threshold columns)")
    metrics = list(dict.fromkeys(table.columns.get_level_values(0)))
    labels = list(dict.fromkeys(table.columns.get_level_values(1)))
    n_idx, n_thr = table.index.nlevels, len(labels)
    rounded = table.astype(float).round(1)
    if n_idx > 1:
        best = rounded.groupby(level=0, sort=False).transform("max")
    else:
        best = pd.DataFrame([rounded.max(axis=0).to_numpy()] * len(rounded), index=rounded.index,
                            columns=rounded.columns)
    spec = "l" * n_idx + " " + " | ".join(["r" * n_thr] * len(metrics))
    names = [(_tex(str(n)).capitalize() if n else "") for n in table.index.names]
    lines = [r"\begin{tabular}{" + spec + "}",
             " & " * (n_idx - 1) + f" & \\multicolumn{{{n_thr * len(metrics)}}}{{c}}"
             r"{\textbf{Thresholds: mm} $/$ \textbf{degrees}} \\",
             " & ".join([rf"\textbf{{{n}}}" if n else "" for n in names]
                        + [f"${lab.replace('/', ' / ')}$" for lab in labels] * len(metrics)) + r" \\",
             rf"\cline{{{n_idx + 1}-{n_idx + n_thr * len(metrics)}}}",
             "&" * n_idx + " " + " & ".join(rf"\multicolumn{{{n_thr}}}{{c}}{{\textbf{{{_tex(m)}}}}}"
                                          for m in metrics) + r" \\",
             r"\hline"]
    for key in table.index:
        keys = key if isinstance(key, tuple) else (key,)
        cells = [_tex(str(k)) for k in keys]
        for col in table.columns:
            v, b = rounded.loc[key, col], best.loc[key, col]
            text = _fmt(float(v))
            cells.append(rf"\textbf{{{text}}}" if text and np.isfinite(b) and v == b else text)
        lines.append(" & ".join(cells) + r" \\")
    lines.append(r"\end{tabular}")
    return "\n".join(lines) + "\n"


def write_tables(csv_paths: Iterable[str | PathLike], out_csv: str | PathLike, out_md: str | PathLike,
                 out_tex: str | PathLike) -> pd.DataFrame:
    """Collect tidy CSVs, write the combined tidy CSV and the paper-layout Markdown and LaTeX.

    Returns:
        The combined tidy table.
    """
    tidy = collect(csv_paths)
    table = paper_table(tidy)
    for path in (out_csv, out_md, out_tex):
        Path(path).parent.mkdir(parents=True, exist_ok=True)
    tidy.to_csv(out_csv, index=False)
    Path(out_md).write_text(to_markdown(table))
    Path(out_tex).write_text(to_latex(table))
    return tidy
