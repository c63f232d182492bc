"""Procedural hairstyles and the bust collider: roots, collisions, lengths, styles, determinism."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from hairlib.head.template import template_head
from hairlib.synth.collision import BustCollider
from hairlib.synth.hairstyle import (
    CURL_PERIOD, CURL_RADIUS, LENGTH_RANGES, WAVE_AMPLITUDE, WAVE_PERIOD, HairstyleParams, generate_hairstyle,
    sample_scalp_roots, wave_parameters,
)


@pytest.fixture(scope="module")
def head():
    return template_head()


@pytest.fixture(scope="module")
def mesh(head):
    return trimesh.Trimesh(head.v_template, head.f, process=False)


@pytest.fixture(scope="module")
def styles(head):
    out = {}
    for style, length in (("straight", "medium"), ("wavy", "long"), ("curly", "short")):
        p = HairstyleParams(style=style, length=length, num_strands=1000, seed=7)
        out[style] = generate_hairstyle(head, p).as_array().astype(np.float64)
    return out


def _lengths(a: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(a, axis=1), axis=2).sum(1)


def _mean_curvature(a: np.ndarray) -> np.ndarray:
    """(N,) mean turning angle per unit length, 1/m."""
    d = np.diff(a, axis=1)
    seg = np.linalg.norm(d, axis=2)
    t = d / seg[..., None]
    ang = np.arccos(np.clip(np.einsum("nkc,nkc->nk", t[:, 1:], t[:, :-1]), -1, 1))
    return (ang / (0.5 * (seg[:, 1:] + seg[:, :-1]))).mean(1)


def test_collider_on_sphere():
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.1)
    col = BustCollider(sphere.vertices, sphere.faces)
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(2000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    r = rng.uniform(0.0, 0.2, 2000)
    pts = dirs * r[:, None]
    sd = col.signed_distance(pts)
    near = np.abs(r - 0.1) < 0.003
    assert np.abs(sd[near] - (r[near] - 0.1)).max() < 3e-4  # the mesh is within 0.2 mm of the sphere
    assert np.array_equal(col.inside(pts)[np.abs(r - 0.1) > 5e-4], (r < 0.1)[np.abs(r - 0.1) > 5e-4])
    pushed = col.push_out(pts, margin=0.002)
    rn = np.linalg.norm(pushed, axis=1)
    moved = r < 0.1 + 0.002 - 1e-9
    assert (rn[moved] > 0.1 + 0.0015).all() and np.allclose(pushed[~moved], pts[~moved])
    assert not col.inside(col.ensure_outside(pts, 0.001)).any()
    with pytest.raises(ValueError, match="collision"):
        BustCollider(sphere.vertices, sphere.faces[:, ::-1])  # inward-facing


def test_roots_area_uniform_on_scalp(head):
    rng = np.random.default_rng(1)
    roots, normals, uv, fi = sample_scalp_roots(head, None, 20000, rng)
    assert np.isin(fi, head.scalp_faces).all() and np.allclose(np.linalg.norm(normals, axis=1), 1)
    assert np.isfinite(uv).all() and uv.min() >= 0 and uv.max() <= 1
    # area-uniform: the share of roots per half of the scalp matches the share of area
    tri = head.v_template[head.f[head.scalp_faces]]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    left = tri.mean(1)[:, 2] > 0
    assert abs((roots[:, 2] > 0).mean() - area[left].sum() / area.sum()) < 0.02


def test_shape_roots_and_no_penetration(head, mesh, styles):
    sv, sf, _ = head.scalp_mesh(head.v_template)
    scalp = trimesh.Trimesh(sv, sf, process=False)
    for style, a in styles.items():
        assert a.shape == (1000, 100, 3), style
        _, dist, _ = trimesh.proximity.closest_point(scalp, a[:, 0])
        assert dist.max() < 0.001, style
        inside = mesh.contains(a.reshape(-1, 3))
        assert not inside.any(), f"{style}: {inside.sum()} points inside the bust"
        seg = np.linalg.norm(np.diff(a, axis=1), axis=2)
        assert (seg.max(1) / seg.mean(1)).max() < 1.5, style  # roughly uniform segments


def test_lengths_by_class(head, styles):
    for (style, a), length in zip(styles.items(), ("medium", "long", "short")):
        lo, hi = LENGTH_RANGES[length]
        L = _lengths(a)
        assert lo <= L.min() and L.max() <= hi, (style, L.min(), L.max())
        assert L.std() > 0.1 * (hi - lo)  # per-strand variation


def test_curly_curvier_than_straight(styles):
    k = {s: np.median(_mean_curvature(a)) for s, a in styles.items()}
    assert k["curly"] > 3 * k["straight"] and k["wavy"] > 1.5 * k["straight"], k


def _local_crossing_deg(a: np.ndarray, radius: float = 0.002, skip: float = 0.01) -> np.ndarray:
    """Undirected angles (deg) between each segment (past ``skip`` m of arc from its root) and
    the nearest segment midpoint of another strand within ``radius`` m: how much neighbouring
    strands cross, the 3D counterpart of a Gabor window's orientation spread."""
    n, p, _ = a.shape
    d = np.diff(a, axis=1)
    seg = np.linalg.norm(d, axis=2)
    keep = (np.cumsum(seg, 1) - 0.5 * seg > skip).ravel()
    pts = (0.5 * (a[:, 1:] + a[:, :-1])).reshape(-1, 3)[keep]
    tan = (d / seg[..., None]).reshape(-1, 3)[keep]
    ids = np.repeat(np.arange(n), p - 1)[keep]
    _, j = cKDTree(pts).query(pts, k=12, distance_upper_bound=radius)
    other = (j < len(pts)) & (ids[np.minimum(j, len(pts) - 1)] != ids[:, None])
    has = other.any(1)
    jj = j[np.arange(len(pts)), np.argmax(other, 1)][has]
    return np.degrees(np.arccos(np.clip(np.abs(np.einsum("nc,nc->n", tan[has], tan[jj])), 0.0, 1.0)))


def test_waves_coherent_in_locks(head, styles):
    """Neighbouring strands wave together: before lock-coherent wave parameters (each strand its
    own phase with probability 0.7) these medians were 25.8 (wavy) and 59.9 deg (curly), straight
    4.6; now about 9 and 22 (2000 strands, seed 7)."""
    k = {}
    for style in ("wavy", "curly"):
        a = generate_hairstyle(head, HairstyleParams(style=style, length="medium", num_strands=2000, seed=7))
        k[style] = float(np.median(_local_crossing_deg(a.as_array().astype(np.float64))))
    k["straight"] = float(np.median(_local_crossing_deg(styles["straight"])))
    assert k["straight"] < 7.0 and k["wavy"] < 13.0 and k["curly"] < 32.0, k
    # jitter off: lock members at least as parallel; straight hair does not depend on it
    a0 = generate_hairstyle(head, HairstyleParams(style="wavy", length="medium", num_strands=2000, seed=7,
                                                  wave_jitter=0.0)).as_array().astype(np.float64)
    assert float(np.median(_local_crossing_deg(a0))) <= k["wavy"] + 0.2
    s1 = generate_hairstyle(head, HairstyleParams(num_strands=200, seed=3, wave_jitter=0.0)).points
    s2 = generate_hairstyle(head, HairstyleParams(num_strands=200, seed=3, wave_jitter=0.5)).points
    assert np.array_equal(s1, s2)


def test_wave_parameters_ranges_and_locks():
    """Per strand uniform over the style's ranges (across seeds), identical within a lock
    without jitter, and nearly so with it; guides' values smooth over the roots."""
    rng = np.random.default_rng(0)
    roots = rng.normal(size=(4000, 3)) * 0.06
    guide_ids = np.sort(rng.choice(4000, 100, replace=False))
    guide_of = guide_ids[cKDTree(roots[guide_ids]).query(roots)[1]]
    length = np.full(4000, 0.2)
    for style, (arng, prng) in (("wavy", (WAVE_AMPLITUDE, WAVE_PERIOD)), ("curly", (CURL_RADIUS, CURL_PERIOD))):
        amps, pers, phs = [], [], []
        for seed in range(40):
            u = np.random.default_rng(seed).random((3, 4000))
            amp, per, ph = wave_parameters(style, roots, guide_of, length, 0.1, np.random.default_rng([seed, 1]), u)
            assert arng[0] <= amp.min() and amp.max() <= arng[1] and prng[0] <= per.min() and per.max() <= prng[1]
            assert 0.0 <= ph.min() and ph.max() < 2 * np.pi
            amps.append(amp[guide_ids]), pers.append(per[guide_ids]), phs.append(ph[guide_ids])
        for vals, (lo, hi) in ((amps, arng), (pers, prng), (phs, (0.0, 2 * np.pi))):
            q = (np.concatenate(vals) - lo) / (hi - lo)
            hist = np.histogram(q, bins=5, range=(0, 1))[0] / q.size
            assert np.abs(hist - 0.2).max() < 0.05, (style, hist)  # uniform marginal over seeds
        amp0, per0, ph0 = wave_parameters(style, roots, guide_of, length, 0.0, np.random.default_rng(1), u)
        assert np.array_equal(amp0, amp0[guide_of]) and np.array_equal(ph0, ph0[guide_of])
        dph = np.angle(np.exp(1j * (ph - ph[guide_of])))
        drift = 2 * np.pi * length * (1 / per - 1 / per[guide_of])  # phase apart from the guide's by the tip
        # both members of a pair are jittered (the guide too): std sqrt(2) * wave_jitter = 0.14 rad
        assert 0.11 < np.std(dph) < 0.17 and 0.11 < np.std(drift) < 0.17, (np.std(dph), np.std(drift))
        assert np.abs(amp / amp[guide_of] - 1).mean() < 0.06
        # smooth over the roots: guides 1-2 cm apart have closer phases than random pairs
        g = roots[guide_ids]
        dist = np.linalg.norm(g[:, None] - g[None], axis=2)
        gap = np.abs(np.angle(np.exp(1j * (ph0[guide_ids][:, None] - ph0[guide_ids][None]))))
        near = (dist > 0.005) & (dist < 0.02)
        assert gap[near].mean() < 0.6 * gap[dist > 0.15].mean()
    assert all(np.array_equal(x, y) for x, y in zip(wave_parameters("straight", roots, guide_of, length, 0.1,
                                                                   np.random.default_rng(0), u),
                                                  (np.zeros(4000), np.ones(4000), np.zeros(4000))))


def test_gravity_and_parting(head, styles):
    a = styles["straight"]
    assert (a[:, -1, 1] < a[:, 0, 1]).mean() > 0.95  # tips hang below roots
    v = generate_hairstyle(head, HairstyleParams(style="wavy", length="long", num_strands=300, seed=2)).as_array()
    assert v[:, -1, 1].mean() < -0.12  # long hair reaches the shoulders
    # left parting (x = +2.5 cm): front-top strands are combed away from it
    top_front = (a[:, 0, 1] > 0.07) & (a[:, 0, 2] > 0.0)
    side = a[top_front, 5, 0] - a[top_front, 0, 0]
    right_of_part = a[top_front, 0, 0] < 0.025 - 0.01
    left_of_part = a[top_front, 0, 0] > 0.025 + 0.01
    assert (side[right_of_part] < 0).mean() > 0.9 and (side[left_of_part] > 0).mean() > 0.9


def test_deterministic_by_seed_and_info(head):
    p = HairstyleParams(style="curly", length="medium", num_strands=200, seed=5)
    a = generate_hairstyle(head, p)
    b = generate_hairstyle(head, p)
    c = generate_hairstyle(head, HairstyleParams(style="curly", length="medium", num_strands=200, seed=6))
    assert np.array_equal(a.points, b.points)
    assert not np.allclose(a.points, c.points)
    info = json.loads(a.info)
    assert info["style"] == "curly" and info["seed"] == 5 and info["num_strands"] == 200


def test_shaped_head(head):
    verts = head.shaped_vertices(np.full(head.num_shape, 2.0))
    a = generate_hairstyle(head, HairstyleParams(num_strands=300, seed=3), vertices=verts).as_array()
    shaped = trimesh.Trimesh(verts, head.f, process=False)
    sv, sf, _ = head.scalp_mesh(verts)
    _, dist, _ = trimesh.proximity.closest_point(trimesh.Trimesh(sv, sf, process=False), a[:, 0])
    assert dist.max() < 0.001
    assert not shaped.contains(a.reshape(-1, 3).astype(np.float64)).any()


def test_bad_params(head):
    with pytest.raises(ValueError, match="style"):
        generate_hairstyle(head, HairstyleParams(style="afro"))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="clumping"):
        generate_hairstyle(head, HairstyleParams(clumping=1.5))
    with pytest.raises(ValueError, match="num_points"):
        generate_hairstyle(head, HairstyleParams(num_points=1))
    with pytest.raises(ValueError, match="wave_jitter"):
        generate_hairstyle(head, HairstyleParams(wave_jitter=-0.1))
    with pytest.raises(ValueError, match="vertices"):
        generate_hairstyle(head, HairstyleParams(num_strands=10), vertices=head.v_template[:100])


@pytest.mark.slow
def test_strand_counts_1k_and_50k(head, mesh):
    small = generate_hairstyle(head, HairstyleParams(num_strands=1000, num_points=100, seed=11))
    assert small.num_strands == 1000 and small.is_uniform and int(small.counts[0]) == 100
    # its time is a benchmark's business (benchmarks/bench_hairstyle.py), not this test's
    big = generate_hairstyle(head, HairstyleParams(style="wavy", length="long", num_strands=50_000, seed=11))
    assert big.num_strands == 50_000 and big.points.shape == (5_000_000, 3)
    sample = big.as_array()[::50].reshape(-1, 3).astype(np.float64)
    assert not mesh.contains(sample).any()
