"""Figures of the run report (matplotlib, Agg): contact sheets of views, masks and orientation maps,
meshes and strands drawn through the scene's cameras beside the input views, loss curves, F-score
bars and the runtime per rule.

Drawings go through the scene's own OpenCV cameras (``x_cam = R X + t``, uv = (column, row)), so a
mesh or strand set drawn over view k sits where the photo shows it. Meshes are drawn with the
painter's algorithm (faces sorted far to near, Lambert shading on the view direction); strands as
line segments coloured by depth. Both are previews, not renders: no visibility test beyond the
painter's order.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

_WHERE = "hairlib.report.figures"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def pick_views(n: int, k: int) -> list[int]:
    """``k`` view indices spread evenly over ``n`` views (all of them when n <= k)."""
    if n <= 0:
        raise ValueError(f"{_WHERE}: no views")
    return list(range(n)) if n <= k else sorted({int(round(i)) for i in np.linspace(0, n - 1, k)})


def contact_sheet(images: Sequence[np.ndarray], titles: Sequence[str], out: str | Path, *, cols: int = 4,
                  suptitle: str = "", cmap: str | None = None) -> Path:
    """A grid of images (uint8 RGB, or grey arrays shown with ``cmap``) written as a PNG."""
    plt = _plt()
    if not images:
        raise ValueError(f"{_WHERE}: contact_sheet of {out} got no images")
    cols = min(cols, len(images))
    rows = (len(images) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.6 * rows + (0.4 if suptitle else 0)), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, img, title in zip(axes.ravel(), images, titles):
        ax.imshow(img, cmap=cmap, vmin=0 if cmap else None, vmax=1 if cmap else None)
        ax.set_title(title, fontsize=8)
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout()
    return _save(fig, out)


def _save(fig, out: str | Path) -> Path:
    plt = _plt()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".tmp" + out.suffix)
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(out)
    return out


def _project(cam, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) world points -> (N, 2) pixels (column, row) and (N,) depth z through an OpenCV camera."""
    xc = X @ np.asarray(cam.R).T + np.asarray(cam.t).reshape(1, 3)
    z = xc[:, 2]
    uv = (xc @ np.asarray(cam.K).T)[:, :2] / np.where(np.abs(z) < 1e-9, 1e-9, z)[:, None]
    return uv, z


def draw_mesh(ax, cam, vertices: np.ndarray, faces: np.ndarray, color: Sequence[float], max_faces: int = 20000,
              seed: int = 0) -> None:
    """Painter's-algorithm drawing of a triangle mesh (world frame) into ``ax`` through ``cam``."""
    from matplotlib.collections import PolyCollection

    v, f = np.asarray(vertices, np.float64), np.asarray(faces, np.int64)
    if len(f) > max_faces:
        f = f[np.random.default_rng(seed).choice(len(f), max_faces, replace=False)]
    uv, z = _project(cam, v)
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
    view = tri.mean(1) - np.asarray(cam.center).reshape(1, 3)
    view /= np.linalg.norm(view, axis=1, keepdims=True) + 1e-12
    shade = np.abs((n * view).sum(1))
    keep = (z[f] > 0).all(1)
    order = np.argsort(-z[f].mean(1)[keep])
    polys = uv[f[keep]][order]
    rgb = np.clip(np.asarray(color, float)[None, :3] * (0.25 + 0.75 * shade[keep][order, None]), 0, 1)
    ax.add_collection(PolyCollection(polys, facecolors=rgb, edgecolors="none"))


def draw_strands(ax, cam, points: np.ndarray, counts: np.ndarray, max_strands: int = 3000, seed: int = 0) -> None:
    """Strand polylines (world frame) into ``ax`` through ``cam``, coloured near (yellow) to far (purple)."""
    from matplotlib.collections import LineCollection

    counts = np.asarray(counts, np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    pick = np.arange(len(counts))
    if len(pick) > max_strands:
        pick = np.sort(np.random.default_rng(seed).choice(len(counts), max_strands, replace=False))
    seg_a, seg_b = [], []
    for i in pick:
        s, c = starts[i], counts[i]
        seg_a.append(np.arange(s, s + c - 1))
        seg_b.append(np.arange(s + 1, s + c))
    a, b = np.concatenate(seg_a), np.concatenate(seg_b)
    uv, z = _project(cam, np.asarray(points, np.float64))
    keep = (z[a] > 0) & (z[b] > 0)
    segs = np.stack([uv[a[keep]], uv[b[keep]]], axis=1)
    depth = 0.5 * (z[a[keep]] + z[b[keep]])
    lo, hi = np.percentile(depth, [2, 98]) if len(depth) else (0.0, 1.0)
    colors = _plt().get_cmap("plasma_r")(np.clip((depth - lo) / max(hi - lo, 1e-9), 0, 1))
    ax.add_collection(LineCollection(segs, colors=colors, linewidths=0.35))


def _frame(ax, cam, title: str) -> None:
    ax.set_xlim(-0.5, cam.width - 0.5)
    ax.set_ylim(cam.height - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_facecolor("white")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=8)


def beside_views(scene, views: Sequence[int], columns: Sequence[tuple[str, object]], out: str | Path,
                 suptitle: str = "") -> Path:
    """One row per view: the input photo, then one drawing per column.

    Args:
        scene: :class:`hairlib.io.scene_types.Scene`.
        views: view indices.
        columns: (title, draw(ax, cam)) pairs.
    """
    from hairlib.io.images import read_image

    plt = _plt()
    cols = 1 + len(columns)
    fig, axes = plt.subplots(len(views), cols, figsize=(2.6 * cols, 2.6 * len(views) + 0.4), squeeze=False)
    for r, k in enumerate(views):
        cam = scene.cameras[k]
        axes[r, 0].imshow(read_image(scene.image_paths[k]))
        _frame(axes[r, 0], cam, f"input {scene.names[k]}")
        for c, (title, draw) in enumerate(columns, start=1):
            draw(axes[r, c], cam)
            _frame(axes[r, c], cam, f"{title} {scene.names[k]}")
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout()
    return _save(fig, out)


def loss_curves(curves: Sequence[tuple[str, str | Path]], out: str | Path) -> Path:
    """Loss curves, one panel per CSV (columns ``step`` and loss terms; ``lr``/``time_s`` skipped), log y."""
    import pandas as pd

    plt = _plt()
    if not curves:
        raise ValueError(f"{_WHERE}: loss_curves of {out} got no CSV")
    fig, axes = plt.subplots(1, len(curves), figsize=(4.2 * len(curves), 3.2), squeeze=False)
    for ax, (title, path) in zip(axes[0], curves):
        df = pd.read_csv(path)
        if "step" not in df.columns:
            raise ValueError(f"{path}: no 'step' column (columns {list(df.columns)})")
        for col in df.columns:
            if col in ("step", "lr", "time_s") or not pd.api.types.is_numeric_dtype(df[col]):
                continue
            y = df[col].to_numpy(float)
            if np.isfinite(y).any():
                ax.plot(df["step"], np.abs(y) if (y[np.isfinite(y)] > 0).all() else y, label=col, lw=1)
        if (df.drop(columns=[c for c in ("step", "lr", "time_s") if c in df]).select_dtypes("number") > 0).all().all():
            ax.set_yscale("log")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("step")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, out)


def fscore_bars(tidy, out: str | Path, title: str = "") -> Path:
    """Grouped bars of the F-score per method (mean over subjects) at each threshold "d/a".

    Args:
        tidy: strand-metric tidy table (``hairlib.metrics.strands.TIDY_COLUMNS``).
    """
    from hairlib.metrics.tables import threshold_label

    plt = _plt()
    df = tidy.copy()
    df["threshold"] = [threshold_label(d, a) for d, a in zip(df["d_mm"], df["a_deg"])]
    labels = list(dict.fromkeys(df.sort_values(["d_mm", "a_deg"])["threshold"]))
    methods = list(dict.fromkeys(df["method"].astype(str)))
    mean = df.groupby(["method", "threshold"])["fscore"].mean()
    fig, ax = plt.subplots(figsize=(max(4.0, 1.2 * len(methods) * len(labels) * 0.5 + 2), 3.2))
    w = 0.8 / len(methods)
    x = np.arange(len(labels))
    for i, m in enumerate(methods):
        vals = [float(mean.get((m, lab), np.nan)) for lab in labels]
        ax.bar(x + (i - (len(methods) - 1) / 2) * w, vals, w, label=m)
    ax.set_xticks(x, [f"{lab} (mm/deg)" for lab in labels])
    ax.set_ylabel("F-score, %")
    ax.set_ylim(0, 105)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, out)


def runtime_bars(runtime, out: str | Path) -> Path:
    """Horizontal bars of the seconds per rule (summed over its jobs), from the runtime table."""
    plt = _plt()
    per_rule = runtime.groupby("rule")["seconds"].sum().sort_values()
    fig, ax = plt.subplots(figsize=(6, 0.3 * len(per_rule) + 1.2))
    ax.barh(per_rule.index, per_rule.to_numpy())
    ax.set_xlabel("seconds (all jobs of the rule)")
    fig.tight_layout()
    return _save(fig, out)
