"""Strand dataset for the strand VAE: aligned strands (N, 100, 3) with style labels.

Default source: procedural hairstyles (:func:`hairlib.synth.hairstyle.generate_hairstyle`)
on the template head with random shape betas ~ N(0, 1), cycling through the 9
style x length classes (straight / wavy / curly x short / medium / long) with random
parting, clumping U(0, 0.8) and noise U(0, 0.8). Hairstyle k of dataset seed s uses
generator seed ``DATASET_SEED_BASE + 100_000 s + k`` (>= 10_000), disjoint from the
evaluation subjects' seeds (< 10_000 by convention).

With ``usc_dir``, the USC-HairSalon ``.data`` files of that folder are read instead
(sorted by name; strands of one point -- bare scalp samples -- dropped; coordinates
multiplied by ``usc_scale`` to metres and expected in the template head's frame), a random
``strands_per_hairstyle`` subset of each, style label "usc".

The ``.npz`` holds: ``strands`` (N, L, 3) float32 aligned (metres, TBN frame, root at 0),
``roots`` (N, 3) float32 world roots, ``face_idx`` (N,) scalp faces, ``style`` (N,) int8
index into ``style_names``, ``length_class`` (N,) int8 index into ``length_names``,
``hairstyle`` (N,) int32 hairstyle index, and per hairstyle ``hs_seed``, ``hs_style``,
``hs_length``, ``hs_parting``, ``hs_clumping``, ``hs_noise``, ``hs_betas``, ``hs_source``,
plus ``meta_json``.
"""

from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path

import numpy as np

from hairlib.head.template import template_head
from hairlib.io.strands import read_strands
from hairlib.io.strandset import StrandSet, resample_strands
from hairlib.prior.alignment import align_strands, scalp_frames

log = logging.getLogger("hairlib.prior")

DATASET_SEED_BASE = 10_000
STYLE_NAMES = ("straight", "wavy", "curly", "usc")
LENGTH_NAMES = ("short", "medium", "long", "unknown")
PARTINGS = ("none", "center", "left", "right")
NUM_POINTS = 100


def hairstyle_seed(dataset_seed: int, k: int) -> int:
    """Generator seed of hairstyle ``k`` in the dataset of seed ``dataset_seed`` (>= 10_000)."""
    return DATASET_SEED_BASE + 100_000 * int(dataset_seed) + int(k)


def _save(out_npz: Path, arrays: dict[str, np.ndarray], meta: dict) -> Path:
    out_npz.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_npz.with_name(f".{out_npz.stem}.tmp{os.getpid()}.npz")
    np.savez_compressed(tmp, **arrays, meta_json=np.array(json.dumps(meta)))
    os.replace(tmp, out_npz)
    return out_npz


def _procedural(num_hairstyles: int, strands_per: int, seed: int) -> tuple[list, dict[str, list]]:
    from hairlib.synth.hairstyle import HairstyleParams, generate_hairstyle

    head = template_head()
    combos = [(s, ln) for s in ("straight", "wavy", "curly") for ln in ("short", "medium", "long")]
    parts, table = [], {k: [] for k in ("seed", "style", "length", "parting", "clumping", "noise", "betas")}
    t0 = time.perf_counter()
    for k in range(num_hairstyles):
        hs_seed = hairstyle_seed(seed, k)
        rng = np.random.default_rng(hs_seed)
        style, length = combos[k % len(combos)]
        betas = rng.normal(0.0, 1.0, head.shapedirs.shape[2])
        params = HairstyleParams(style=style, length=length, num_strands=strands_per, num_points=NUM_POINTS,
                                 parting=PARTINGS[int(rng.integers(len(PARTINGS)))],
                                 clumping=float(rng.uniform(0, 0.8)), noise=float(rng.uniform(0, 0.8)), seed=hs_seed)
        verts = head.shaped_vertices(betas)
        strands = generate_hairstyle(head, params, vertices=verts).as_array()
        local, face_idx, roots = align_strands(strands, scalp_frames(head, verts))
        parts.append((local, roots, face_idx, STYLE_NAMES.index(style), LENGTH_NAMES.index(length)))
        for key, val in (("seed", hs_seed), ("style", style), ("length", length), ("parting", params.parting),
                         ("clumping", params.clumping), ("noise", params.noise), ("betas", betas)):
            table[key].append(val)
        if (k + 1) % max(1, num_hairstyles // 10) == 0 or k + 1 == num_hairstyles:
            log.info("strand dataset: %d/%d hairstyles (%.1f s)", k + 1, num_hairstyles, time.perf_counter() - t0)
    return parts, table


def _usc(usc_dir: Path, num_hairstyles: int, strands_per: int, seed: int, usc_scale: float) -> tuple[list, dict[str, list]]:
    files = sorted(p for p in usc_dir.iterdir() if p.suffix.lower() == ".data")
    if not files:
        raise ValueError(f"{usc_dir}: no .data files (USC-HairSalon) in this folder")
    files = files[:num_hairstyles] if num_hairstyles > 0 else files
    head = template_head()
    frames = scalp_frames(head)
    rng = np.random.default_rng(seed)
    parts, table = [], {k: [] for k in ("seed", "style", "length", "parting", "clumping", "noise", "betas")}
    for path in files:
        ss = read_strands(path)
        keep = np.flatnonzero(ss.counts > 1)
        if keep.size == 0:
            raise ValueError(f"{path}: no strand with more than one point")
        pick = np.sort(rng.choice(keep, size=min(strands_per, keep.size), replace=False))
        sub = ss.subset(pick)
        sub = StrandSet(sub.points * np.float32(usc_scale), sub.counts)
        arr = resample_strands(sub, NUM_POINTS).as_array()
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{path}: non-finite coordinates")
        local, face_idx, roots = align_strands(arr, frames)
        parts.append((local, roots, face_idx, STYLE_NAMES.index("usc"), LENGTH_NAMES.index("unknown")))
        for key, val in (("seed", -1), ("style", "usc"), ("length", "unknown"), ("parting", path.name),
                         ("clumping", np.nan), ("noise", np.nan), ("betas", np.zeros(head.shapedirs.shape[2]))):
            table[key].append(val)
    return parts, table


def build_strand_dataset(out_npz: str | Path, *, num_hairstyles: int, strands_per_hairstyle: int, seed: int,
                         usc_dir: str | Path | None = None, usc_scale: float = 1.0) -> Path:
    """Build the aligned strand dataset and write it to ``out_npz`` (see the module docstring).

    Args:
        num_hairstyles: procedural hairstyles to grow (>= 1), or at most this many USC files (0: all).
        strands_per_hairstyle: strands kept per hairstyle (>= 1).
        seed: dataset seed (>= 0): hairstyle generator seeds and USC subsampling.
        usc_dir: folder of USC-HairSalon ``.data`` files; None: procedural.
        usc_scale: multiplies USC coordinates to give metres in the template's frame.
    Returns:
        ``out_npz`` as a Path.
    """
    out_npz = Path(out_npz)
    if int(strands_per_hairstyle) < 1:
        raise ValueError(f"{out_npz}: strands_per_hairstyle must be >= 1, got {strands_per_hairstyle}")
    if int(seed) < 0:
        raise ValueError(f"{out_npz}: seed must be >= 0, got {seed}")
    t0 = time.perf_counter()
    if usc_dir is not None:
        usc_dir = Path(usc_dir)
        if not usc_dir.is_dir():
            raise ValueError(f"{usc_dir}: usc_dir is not a folder")
        parts, table = _usc(usc_dir, int(num_hairstyles), int(strands_per_hairstyle), int(seed), float(usc_scale))
        source = f"usc:{usc_dir}"
    else:
        if int(num_hairstyles) < 1:
            raise ValueError(f"{out_npz}: num_hairstyles must be >= 1, got {num_hairstyles}")
        parts, table = _procedural(int(num_hairstyles), int(strands_per_hairstyle), int(seed))
        source = "procedural"
    arrays = {
        "strands": np.concatenate([p[0] for p in parts]).astype(np.float32),
        "roots": np.concatenate([p[1] for p in parts]).astype(np.float32),
        "face_idx": np.concatenate([p[2] for p in parts]).astype(np.int64),
        "style": np.concatenate([np.full(len(p[0]), p[3], np.int8) for p in parts]),
        "length_class": np.concatenate([np.full(len(p[0]), p[4], np.int8) for p in parts]),
        "hairstyle": np.concatenate([np.full(len(p[0]), i, np.int32) for i, p in enumerate(parts)]),
        "style_names": np.array(STYLE_NAMES), "length_names": np.array(LENGTH_NAMES),
        "hs_seed": np.array(table["seed"], np.int64), "hs_style": np.array(table["style"]),
        "hs_length": np.array(table["length"]), "hs_parting": np.array(table["parting"]),
        "hs_clumping": np.array(table["clumping"], np.float64), "hs_noise": np.array(table["noise"], np.float64),
        "hs_betas": np.stack(table["betas"]).astype(np.float64),
    }
    meta = {"source": source, "seed": int(seed), "num_hairstyles": len(parts), "strands_per_hairstyle":
            int(strands_per_hairstyle), "num_points": NUM_POINTS, "seed_base": DATASET_SEED_BASE,
            "units": "metres, TBN frame of the closest scalp face, root at the origin",
            "seconds": round(time.perf_counter() - t0, 2)}
    log.info("strand dataset: %d strands from %d hairstyles in %.1f s -> %s", len(arrays["strands"]), len(parts),
             meta["seconds"], out_npz)
    return _save(out_npz, arrays, meta)


def load_strand_dataset(path: str | Path) -> dict[str, np.ndarray]:
    """Read a dataset written by :func:`build_strand_dataset`; ValueError naming a missing key."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such strand dataset")
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    for key in ("strands", "style", "hairstyle", "style_names"):
        if key not in data:
            raise ValueError(f"{path}: strand dataset lacks key {key!r}")
    s = data["strands"]
    if s.ndim != 3 or s.shape[2] != 3:
        raise ValueError(f"{path}: key 'strands' must be (N, L, 3), got {s.shape}")
    return data
