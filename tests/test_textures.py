"""Scalp texel grid, Z_LR subsampling, hairstyle <-> latent texture round trip, texture dataset."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from hairlib.head.template import template_head, uv_signed_areas
from hairlib.prior.alignment import scalp_frames, unalign_strands
from hairlib.prior.textures import (TextureDataset, build_texture_dataset, hairstyle_to_texture, scalp_grid,
                                    subsample_texture, texel_uv, texture_to_random_strands,
                                    texture_to_strands)
from hairlib.synth.hairstyle import sample_scalp_roots

torch.set_num_threads(1)
L = 20


@pytest.fixture(scope="module")
def head():
    return template_head()


class TipVAE(torch.nn.Module):
    """Stand-in strand VAE, exact on straight strands: z[:3] = tip (local), z[3:] a fixed random projection."""

    num_points = L

    def __init__(self) -> None:
        super().__init__()
        self.W = torch.nn.Parameter(torch.randn(3 * L, 61, generator=torch.Generator().manual_seed(0)) * 0.1,
                                    requires_grad=False)

    def encode(self, x):
        z = torch.cat([x[:, -1], x.reshape(len(x), -1) @ self.W], 1)
        return z, torch.zeros_like(z)

    def decode(self, z):
        return torch.linspace(0, 1, L)[None, :, None] * z[:, None, :3]


def test_scalp_grid_on_mesh_and_mask_matches_uv_coverage(head):
    pts, mask, face = scalp_grid(head, None, 128)
    assert pts.shape == (128, 128, 3) and mask.dtype == bool
    assert np.isnan(pts[~mask]).all() and np.isfinite(pts[mask]).all() and (face[~mask] == -1).all()
    verts, faces, _ = head.scalp_mesh(head.v_template)
    _, dist, _ = trimesh.proximity.closest_point(trimesh.Trimesh(verts, faces, process=False), pts[mask][::7])
    assert dist.max() < 1e-7
    area = uv_signed_areas(head.scalp_uv, head.f[head.scalp_faces]).sum()
    assert mask.mean() == pytest.approx(area, abs=0.01)
    # every masked texel centre lies in its face's UV triangle; sampled unmasked ones in none
    uv = texel_uv(128)
    tri = head.scalp_uv[head.f[face[mask]]]
    m = np.stack([tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]], -1)
    lam = np.linalg.solve(m, (uv[mask] - tri[:, 0])[..., None])[..., 0]
    assert lam.min() > -1e-6 and lam.sum(1).max() < 1 + 1e-6
    all_tri = head.scalp_uv[head.f[head.scalp_faces]]
    off = uv[~mask][np.random.default_rng(0).choice((~mask).sum(), 200, replace=False)]
    a, b, c = all_tri[:, 0], all_tri[:, 1], all_tri[:, 2]
    cross = lambda p, q, r: (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])  # noqa: E731
    p = off[:, None]
    inside = (cross(a, b, p) > 1e-9) & (cross(b, c, p) > 1e-9) & (cross(c, a, p) > 1e-9)
    assert not inside.any()
    # the grid follows shaped vertices
    shifted = head.v_template + np.array([0.0, 0.01, 0.0])
    pts2, mask2, _ = scalp_grid(head, shifted, 128)
    assert np.array_equal(mask, mask2) and np.allclose(pts2[mask], pts[mask] + [0, 0.01, 0])


def test_subsample_offsets_partition_the_texture():
    Z = np.arange(2 * 256 * 256).reshape(2, 256, 256)
    hits = np.zeros((256, 256), int)
    for si in range(8):
        for sj in range(8):
            lr = subsample_texture(Z, si, sj)
            assert lr.shape == (2, 32, 32)
            q, r = 5, 31
            assert lr[1, q, r] == Z[1, si + 8 * q, sj + 8 * r]  # paper: i = s_i + 8q, j = s_j + 8r
            hits[si::8, sj::8] += 1
    assert (hits == 1).all()
    assert torch.equal(subsample_texture(torch.arange(256 * 256).reshape(256, 256), 3, 2)[0], torch.arange(2, 256, 8) + 3 * 256)
    with pytest.raises(ValueError, match="offsets"):
        subsample_texture(Z, 8, 0)


def _straight_hairstyle(head, n: int, seed: int = 0):
    """Strands along the face normal with length 0.05 + 0.1 u(root) m (a known answer per texel)."""
    rng = np.random.default_rng(seed)
    roots, _, uv, face = sample_scalp_roots(head, None, n, rng)
    frames = scalp_frames(head)
    length = 0.05 + 0.1 * uv[:, 0]
    local = np.zeros((n, L, 3))
    local[..., 2] = np.linspace(0, 1, L)[None] * length[:, None]
    return unalign_strands(local, frames, roots, face)


def test_texture_round_trip_with_stand_in_vae(head):
    vae = TipVAE()
    world = _straight_hairstyle(head, 6000)
    Z, mask = hairstyle_to_texture(world, head, None, vae, resolution=64)
    assert Z.shape == (64, 64, 64) and Z.dtype == np.float32 and (Z[:, ~mask] == 0).all()
    u = texel_uv(64)[..., 0]
    # texel codes: local tip (0, 0, length of the nearest-root strand); NN error ~ texel spacing
    assert np.abs(Z[:2, mask]).max() < 1e-5
    assert np.abs(Z[2, mask] - (0.05 + 0.1 * u[mask])).mean() < 0.002
    hs = texture_to_strands(Z, mask, head, None, vae)
    pts, gmask, face = scalp_grid(head, None, 64)
    arr = hs.as_array()
    assert hs.num_strands == mask.sum() and np.allclose(arr[:, 0], pts[mask], atol=1e-6)
    frames = scalp_frames(head)
    normals = frames.normals[frames.rows(face[mask])]
    d = arr[:, -1] - arr[:, 0]
    assert np.allclose(np.linalg.norm(d, axis=1), Z[2, mask], atol=1e-5)
    assert np.einsum("nc,nc->n", d / np.linalg.norm(d, axis=1, keepdims=True), normals).min() > 1 - 1e-5
    # a 8 x 8 subsample decodes onto its own texels of the 64 x 64 grid
    lr = texture_to_strands(subsample_texture(Z, 3, 5), np.ones((8, 8), bool), head, None, vae,
                            grid_resolution=64, offset=(3, 5))
    sub = subsample_texture(mask, 3, 5)
    assert lr.num_strands == sub.sum() and np.allclose(lr.roots, pts[3::8, 5::8][sub], atol=1e-6)
    with pytest.raises(ValueError, match="textures.py"):
        hairstyle_to_texture(np.zeros((0, L, 3)), head, None, vae, resolution=64)


def test_random_strands_from_full_and_low_resolution_textures(head):
    """1024 strands at random on-scalp texels; LR codes interpolated from on-scalp texels only."""
    vae = TipVAE()
    R, f, off = 64, 8, (3, 5)
    pts, gmask, _ = scalp_grid(head, None, R)
    u, v = texel_uv(R)[..., 0], texel_uv(R)[..., 1]
    Z = np.zeros((64, R, R), np.float32)
    Z[2] = np.where(gmask, 0.05 + 0.1 * u + 0.05 * v, 0.0)  # tip length linear in UV on the scalp
    full = texture_to_random_strands(Z, gmask, head, None, vae, num_strands=500, grid_resolution=R, seed=1)
    assert full.num_strands == 500
    roots = full.roots
    tree_idx = np.array([np.flatnonzero(np.all(np.isclose(pts[gmask], r, atol=1e-6), axis=1))[0] for r in roots[:50]])
    lengths = np.linalg.norm(full.as_array()[:50, -1] - roots[:50], axis=1)
    assert np.allclose(lengths, Z[2][gmask][tree_idx], atol=1e-5)  # exact texel codes at r = R
    # more strands than on-scalp texels: all of them, once each
    every = texture_to_random_strands(Z, gmask, head, None, vae, num_strands=10 ** 6, grid_resolution=R)
    assert every.num_strands == gmask.sum()
    # LR subsample: off-scalp texels carry garbage that must not leak into decoded strands
    lr = subsample_texture(Z, *off).copy()
    lr_mask = subsample_texture(gmask, *off)
    lr[2][~lr_mask] = 50.0
    hs = texture_to_random_strands(lr, np.ones((8, 8), bool), head, None, vae, num_strands=300, grid_resolution=R,
                                   offset=off, seed=2)
    assert 250 <= hs.num_strands <= 300
    ln = np.linalg.norm(hs.as_array()[:, -1] - hs.roots, axis=1)
    assert ln.max() < 0.05 + 0.1 + 0.05 + 1e-4 and ln.min() > 0.05 - 1e-4  # interpolated, never the garbage
    # a full-grid texel on an LR texel centre takes that texel's code exactly
    q, t = np.argwhere(lr_mask)[len(np.argwhere(lr_mask)) // 2]
    hs_all = texture_to_random_strands(lr, np.ones((8, 8), bool), head, None, vae, num_strands=10 ** 6,
                                       grid_resolution=R, offset=off)
    target = pts[off[0] + f * q, off[1] + f * t]
    k = np.flatnonzero(np.all(np.isclose(hs_all.roots, target, atol=1e-6), axis=1))
    assert len(k) == 1
    assert abs(np.linalg.norm(hs_all.as_array()[k[0], -1] - target) - lr[2, q, t]) < 1e-5
    with pytest.raises(ValueError, match="does not match"):
        texture_to_random_strands(lr, np.ones((4, 4), bool), head, None, vae, grid_resolution=R, offset=off)


def test_texture_dataset_compact_storage(head, tmp_path):
    vae = TipVAE()
    styles = [_straight_hairstyle(head, 3000, seed=s) for s in (1, 2)]
    from hairlib.prior.augment import AugmentConfig

    out = build_texture_dataset(tmp_path / "tex.npz", styles, vae, head, resolution=256, num_augment=1, seed=0,
                                augment_config=AugmentConfig(p_stretch=1.0, stretch_range=(0.7, 0.8)))
    ds = TextureDataset(out)
    assert len(ds) == 4 and ds.resolution == 256 and list(ds.hairstyle_id) == [0, 0, 1, 1]
    Z0, mask = hairstyle_to_texture(styles[1], head, None, vae, resolution=256)
    assert np.array_equal(ds.mask, mask) and np.allclose(ds.texture(2), Z0, atol=1e-6)
    # the augmented copy is the same hairstyle stretched by one shared factor in [0.7, 0.8]
    ratio = ds.texture(3)[2, mask] / ds.texture(2)[2, mask]
    assert 0.7 - 1e-4 < ratio.min() and ratio.max() < 0.8 + 1e-4 and np.ptp(ratio) < 1e-4
    y, m = ds.batch(np.array([2, 0]), np.array([[1, 6], [0, 0]]))
    assert y.shape == (2, 64, 32, 32) and torch.equal(m[0], torch.from_numpy(mask[1::8, 6::8]))
    assert np.allclose(y[0].numpy(), Z0[:, 1::8, 6::8], atol=1e-6)
    np.savez(tmp_path / "bad.npz", latents=np.zeros((3, 64)), mask=mask)
    with pytest.raises(ValueError, match="bad.npz.*index"):
        TextureDataset(tmp_path / "bad.npz")


def test_train_and_evaluate_writes_samples_and_report(head, tmp_path):
    from hairlib.prior.train_diffusion import (evaluate_diffusion, load_diffusion, resolve_profile, split_textures,
                                               train_diffusion_prior)

    vae = TipVAE()
    npz = build_texture_dataset(tmp_path / "tex.npz", [_straight_hairstyle(head, 2000, seed=s) for s in range(3)],
                                vae, head, num_augment=0)
    over = {"unet": {"model_channels": 8, "channel_mult": (1, 2), "num_blocks": 1, "attn_resolutions": (16,),
                     "dropout": 0.0}, "steps": 10}
    path = train_diffusion_prior(npz, None, tmp_path, profile="test", device="cpu", overrides=over, evaluate=False,
                                 num_threads=1)
    ds = TextureDataset(npz)
    train, held = split_textures(ds)
    assert list(held) == [2] and list(train) == [0, 1]
    cfg = resolve_profile("test", {**over, "num_samples": 1, "realism_samples": 3})
    res = evaluate_diffusion(load_diffusion(path), ds, held, train, vae, head, tmp_path, cfg)
    assert len(res["samples"]) == 3 and res["samples"][0].num_strands == 1024  # 1024-strand hairstyles
    names = {p.name for p in (tmp_path / "samples").iterdir()}
    assert names == {"sample_000.hair", "sample_000.png"}  # num_samples of the realism_samples are written
    real = res["realism"]
    assert real["sample"]["hairstyles"] == 3 and real["train"]["hairstyles"] == 2  # every training texture
    assert 0.0 <= real["train"]["inside_share"] < 0.05 and real["train"]["length_mean_m"] > 0
    csv = (tmp_path / "reports" / "diffusion_eval.csv").read_text().splitlines()
    assert csv[0] == "section,metric,value,reference" and sum(r.startswith("held_out_L_diff") for r in csv) == 7
    assert (tmp_path / "reports" / "diffusion_eval.md").read_text().startswith("# Diffusion prior evaluation")
