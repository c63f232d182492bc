"""Entry functions of the report rules (workflow/rules/report.smk): per-subject figures, the H3DS
and runtime tables, the F-score / loss / runtime plots, and the tables as HTML for the report."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

log = logging.getLogger("hairlib")
NUM_VIEWS = 3  # views drawn beside the inputs
SHEET_VIEWS = 8  # views in a contact sheet


def _scene(scene_dir):
    from ..io.scene import load_scene

    return load_scene(scene_dir)


def figure_views(scene_dir: str | Path, out: str | Path) -> Path:
    """Contact sheet of up to SHEET_VIEWS input views."""
    from ..io.images import read_image
    from ..report.figures import contact_sheet, pick_views

    sc = _scene(scene_dir)
    ks = pick_views(len(sc.names), SHEET_VIEWS)
    return contact_sheet([read_image(sc.image_paths[k]) for k in ks], [f"view {sc.names[k]}" for k in ks], out)


def figure_masks(masks_dir: str | Path, out: str | Path) -> Path:
    """Hair and bust masks (``masks/{hair,bust}/NNN.png``) of up to SHEET_VIEWS / 2 views, hair over bust."""
    from ..io.images import read_mask
    from ..report.figures import contact_sheet, pick_views

    root = Path(masks_dir)
    names = sorted(p.stem for p in (root / "hair").glob("*.png"))
    if not names:
        raise ValueError(f"{root / 'hair'}: no masks")
    imgs, titles = [], []
    for k in pick_views(len(names), SHEET_VIEWS):
        hair = read_mask(root / "hair" / f"{names[k]}.png")
        bust = read_mask(root / "bust" / f"{names[k]}.png") if (root / "bust" / f"{names[k]}.png").is_file() else 0 * hair
        rgb = np.stack([hair, 0.6 * bust, 0.3 * bust + 0.1 * hair], -1)
        imgs.append((np.clip(rgb, 0, 1) * 255).astype(np.uint8))
        titles.append(f"{names[k]} hair (red) / bust (green)")
    return contact_sheet(imgs, titles, out)


def figure_orientation(orient_dir: str | Path, out: str | Path) -> Path:
    """The orientation previews (``orientation/NNN.png``, colour = angle) of up to SHEET_VIEWS views."""
    from ..io.images import read_image
    from ..report.figures import contact_sheet, pick_views

    files = sorted(Path(orient_dir).glob("*.png"))
    if not files:
        raise ValueError(f"{orient_dir}: no orientation previews (NNN.png)")
    ks = pick_views(len(files), SHEET_VIEWS)
    return contact_sheet([read_image(files[k]) for k in ks], [f"orientation {files[k].stem}" for k in ks], out)


def figure_meshes(scene_dir: str | Path, meshes: Sequence[str | Path], out: str | Path) -> Path:
    """Stage I meshes (hair brown, bust grey; world frame, metres) drawn from NUM_VIEWS cameras beside the inputs."""
    from ..io.meshes import read_mesh
    from ..report.figures import beside_views, draw_mesh, pick_views

    sc = _scene(scene_dir)
    colors = [(0.55, 0.35, 0.2), (0.75, 0.75, 0.75)]
    loaded = [(read_mesh(p), colors[i % 2]) for i, p in enumerate(meshes)]

    def draw(ax, cam):
        for m, c in loaded[::-1]:  # bust first, hair over it
            draw_mesh(ax, cam, m.vertices, m.faces, c)

    return beside_views(sc, pick_views(len(sc.names), NUM_VIEWS), [("meshes", draw)], out)


def figure_strands(scene_dir: str | Path, strands: str | Path, out: str | Path, method: str) -> Path:
    """Predicted strands beside the input views and, when the scene has it, the ground truth."""
    from ..io.strands import read_strands
    from ..report.figures import beside_views, draw_strands, pick_views

    sc = _scene(scene_dir)
    pred = read_strands(strands)
    cols = [(method, lambda ax, cam: draw_strands(ax, cam, pred.points, pred.counts))]
    if sc.gt_strands is not None:
        gt = read_strands(sc.gt_strands)
        cols.append(("ground truth", lambda ax, cam: draw_strands(ax, cam, gt.points, gt.counts)))
    return beside_views(sc, pick_views(len(sc.names), NUM_VIEWS), cols, out)


def latest_curves(runs_dir: str | Path, name: str) -> Path:
    """The newest ``runs_dir/*/curves/<name>.csv`` (the prior trainers' run folders are keyed by a hash,
    ``hairlib.pipeline.common.training_run_dir``). Raises ValueError naming the folder when there is none."""
    found = sorted(Path(runs_dir).glob(f"*/curves/{name}.csv"), key=lambda p: p.stat().st_mtime)
    if not found:
        raise ValueError(f"{runs_dir}: no training curves */curves/{name}.csv")
    return found[-1]


def figure_curves(curves: Sequence[tuple[str, str | Path]], out: str | Path) -> Path:
    """Loss curves, one panel per (title, curves.csv)."""
    from ..report.figures import loss_curves

    return loss_curves(curves, out)


def figure_fscore(csvs: Sequence[str | Path], out: str | Path, title: str = "") -> Path:
    """F-score bars per method and threshold from tidy strand-metric CSVs (a table or per-job files)."""
    import pandas as pd

    from ..report.figures import fscore_bars

    return fscore_bars(pd.concat([pd.read_csv(c) for c in csvs], ignore_index=True), out, title)


def table_h3ds(csvs: Sequence[str | Path], out_csv, out_md, out_tex) -> None:
    """Rule ``h3ds_table``: results/tables/h3ds.{csv,md,tex}."""
    from ..report.tables import h3ds_table, write_plain

    df = h3ds_table(csvs)
    write_plain(df, out_csv, out_md, out_tex)
    log.info("H3DS table:\n%s", df.to_string(index=False))


def table_runtime(bench_dir: str | Path, out_csv, out_md, out_tex, out_png=None) -> None:
    """Rule ``runtime_table``: seconds and peak memory per rule and job from Snakemake's benchmark TSVs."""
    from ..report.figures import runtime_bars
    from ..report.tables import runtime_table, write_plain

    df = runtime_table(bench_dir)
    write_plain(df, out_csv, out_md, out_tex)
    if out_png:
        runtime_bars(df, out_png)
    log.info("runtime table: %d jobs of %d rules, %.1f s in all", len(df), df["rule"].nunique(), df["seconds"].sum())


def table_html(md_path: str | Path, out_html: str | Path) -> Path:
    """A Markdown table (results/tables/*.md) as an HTML fragment page for the report."""
    import html

    lines = [ln for ln in Path(md_path).read_text().splitlines() if ln.startswith("|")]
    if len(lines) < 2:
        raise ValueError(f"{md_path}: no Markdown table")
    cells = lambda ln: [html.escape(c.strip().replace("\\|", "|")) for c in ln.strip().strip("|").split(" | ")]  # noqa: E731
    head = "".join(f"<th>{c}</th>" for c in cells(lines[0]))
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in cells(ln)) + "</tr>" for ln in lines[2:])
    out = Path(out_html)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".tmp" + out.suffix)
    tmp.write_text(f"<html><body><table border='1' cellpadding='3'><tr>{head}</tr>{body}</table></body></html>\n")
    tmp.replace(out)
    return out
