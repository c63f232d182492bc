"""Training of the hairstyle diffusion prior D (EDM on Z_LR), rule ``diffusion_prior``.

Outputs under ``out_dir``: ``diffusion.pt`` (EMA weights, config, sigma_data),
``checkpoints/diffusion/ckpt_step{N}.pt`` (exact resume), ``curves/diffusion.{csv,png}``,
``samples/`` (decoded sampled hairstyles) and ``reports/diffusion_eval.{csv,md}``.

Optimiser (supplement): AdamW, lr 1e-4, betas (0.95, 0.999), eps 1e-6, weight decay 1e-3;
inverse-decay schedule lr = base (1 + step / inv_gamma)^-power (1 - warmup^(step + 1)) with
inv_gamma 20000, power 1, warmup 0.99 (k-diffusion's InverseLR); EMA of the weights.

Latent scale (config key ``latent_scale``): "unit" (default) divides the VAE codes by the
standard deviation s of the on-scalp training latents before the diffusion sees them, as
Latent Diffusion scales its latents to unit variance; sd is then estimated on the scaled
codes (~1) and every sigma -- the sampler's, the held-out buckets, the denoising gain at
sigma = 0.5 -- is in scaled units (sigma = 0.5 is noise of half the data's spread whatever
the VAE's code scale; the report also gives s, so sigma s is the same noise in code units).
"none" trains on the raw codes (s = 1), the paper's wording.
"""

from __future__ import annotations

import copy
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hairlib.device import configure_torch
from hairlib.prior.config import DIFFUSION_PROFILES, DiffusionConfig
from hairlib.prior.edm import EDMLoss, EDMPrecond, estimate_sigma_data
from hairlib.prior.textures import TextureDataset
from hairlib.prior.training import EMA, CheckpointManager, CurveLogger, LossGuard, atomic_torch_save
from hairlib.prior.unet import UNet, UNetConfig
from hairlib.stage_config import config_dict, override, write_config

log = logging.getLogger(__name__)

HELD_OUT_FRACTION = 0.1


def inverse_lr_factor(step: int, inv_gamma: float = 20000.0, power: float = 1.0, warmup: float = 0.99) -> float:
    """lr / base_lr at optimisation step ``step`` (0-based): (1 + step/inv_gamma)^-power (1 - warmup^(step+1))."""
    return (1.0 + step / inv_gamma) ** (-power) * (1.0 - warmup ** (step + 1))


class InverseLR(torch.optim.lr_scheduler.LRScheduler):
    """Inverse-decay learning rate with exponential warm-up (see :func:`inverse_lr_factor`)."""

    def __init__(self, optimizer: torch.optim.Optimizer, inv_gamma: float = 20000.0, power: float = 1.0,
                 warmup: float = 0.99, last_epoch: int = -1) -> None:
        if inv_gamma <= 0 or not 0.0 <= warmup < 1.0:
            raise ValueError(f"prior/train_diffusion.py: InverseLR needs inv_gamma > 0 and warmup in [0, 1), "
                             f"got {inv_gamma}, {warmup}")
        self.inv_gamma, self.power, self.warmup = float(inv_gamma), float(power), float(warmup)
        super().__init__(optimizer, last_epoch)

    def get_lr(self) -> list[float]:
        f = inverse_lr_factor(self.last_epoch, self.inv_gamma, self.power, self.warmup)
        return [base * f for base in self.base_lrs]


def diffusion_config(profile: str, overrides: dict[str, Any] | None = None) -> DiffusionConfig:
    """The ``profile``'s :class:`~hairlib.prior.config.DiffusionConfig` with ``overrides`` (fields;
    ``unet`` takes a mapping of its sizes) applied; ValueError naming the config key."""
    if profile not in DIFFUSION_PROFILES:
        raise ValueError(f"config key 'profile': unknown profile {profile!r}; choose one of {sorted(DIFFUSION_PROFILES)}")
    return override(DIFFUSION_PROFILES[profile], overrides, "diffusion")


def as_dict(cfg: DiffusionConfig, profile: str | None = None) -> dict[str, Any]:
    """The plain-data form of ``cfg`` that the trainer, its checkpoints and ``diffusion.pt`` carry
    (``profile``: the profile's name for the report, "custom" when unknown)."""
    out = {k: v for k, v in config_dict(cfg).items() if k != "__config__"}
    out["profile"] = profile or "custom"
    return out


def resolve_profile(profile: str, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """:func:`as_dict` of :func:`diffusion_config` (the plain config of ``profile``)."""
    return as_dict(diffusion_config(profile, overrides), profile)


def split_textures(ds: TextureDataset) -> tuple[np.ndarray, np.ndarray]:
    """(train, held-out) texture indices; held-out = every texture of the last 10% of hairstyles.

    With a single hairstyle the held-out set is its textures too (reported as such).
    """
    hs = np.unique(ds.hairstyle_id)
    n_out = int(round(HELD_OUT_FRACTION * len(hs)))
    n_out = min(max(n_out, 1), len(hs) - 1) if len(hs) > 1 else 0
    out_ids = hs[len(hs) - n_out:]
    held = np.isin(ds.hairstyle_id, out_ids)
    train = np.flatnonzero(~held)
    return train, (np.flatnonzero(held) if n_out else train)


def build_model(cfg: dict[str, Any], sigma_data: float, in_channels: int, latent_scale: float = 1.0) -> EDMPrecond:
    """EDMPrecond(UNet) of the config's sizes for (C, 32, 32) inputs."""
    ucfg = UNetConfig(in_channels=in_channels, resolution=32, **cfg["unet"])
    return EDMPrecond(UNet(ucfg), sigma_data, latent_scale)


def latent_scale_of(cfg: dict[str, Any], on_scalp: np.ndarray) -> float:
    """s for config key ``diffusion.latent_scale``: "unit" = std of the on-scalp codes, "none" = 1."""
    mode = cfg.get("latent_scale", "unit")
    if mode == "none":
        return 1.0
    if mode == "unit":
        return estimate_sigma_data(on_scalp)
    raise ValueError(f"config key 'diffusion.latent_scale': {mode!r}; choose 'unit' or 'none'")


def load_diffusion(path: str | Path, device: str | torch.device = "cpu") -> EDMPrecond:
    """The EMA denoiser saved by :func:`train_diffusion_prior` (eval mode)."""
    path = Path(path)
    try:
        state = torch.load(path, map_location=device, weights_only=False)
    except Exception as exc:  # noqa: BLE001 - re-raised naming the file
        raise ValueError(f"{path}: cannot load diffusion prior ({type(exc).__name__}: {exc})") from exc
    for k in ("model", "config", "sigma_data", "in_channels"):
        if k not in state:
            raise ValueError(f"{path}: diffusion prior lacks key {k!r}")
    model = build_model(state["config"], float(state["sigma_data"]), int(state["in_channels"]),
                        float(state.get("latent_scale", 1.0)))
    model.load_state_dict(state["model"])
    return model.to(device).eval()


def train_diffusion_prior(textures_npz: str | Path, vae_path: str | Path | None, out_dir: str | Path, *,
                          config: DiffusionConfig | None = None, profile: str = "preview", device: Any = "auto",
                          seed: int | None = None, resume: bool = True, overrides: dict[str, Any] | None = None,
                          max_steps: int | None = None, evaluate: bool = True, num_threads: int | None = None) -> Path:
    """Train D on the latent textures; returns the path of ``out_dir/diffusion.pt`` (and writes the
    resolved config to ``out_dir/config.json``).

    Args:
        textures_npz: output of :func:`hairlib.prior.textures.build_texture_dataset`.
        vae_path: the strand VAE (for decoding samples in the evaluation); may be None
            when ``evaluate`` is False.
        config: the resolved config (rule ``diffusion_prior``); None: the ``profile``'s.
        device: config key ``device`` or a ``torch.device``.
        seed: replaces the config's ``seed`` when given.
        resume: continue from the newest checkpoint in ``out_dir/checkpoints/diffusion``.
        overrides: config fields to replace.
        max_steps: stop after this many steps (checkpoint written) without finishing,
            to simulate an interrupted run; None runs the config's ``steps``.
        num_threads: torch CPU threads (the rule's ``threads``); None leaves torch's setting.
            On a CPU shared with other jobs 1 thread can be far faster than 2 (spin-waiting threads).
    """
    dcfg = config if config is not None else diffusion_config(profile)
    dcfg = override(dcfg, {**(overrides or {}), **({} if seed is None else {"seed": int(seed)})}, "diffusion")
    seed = int(dcfg.seed)
    # the report names the profile this config is (with the seed set aside), else "custom"
    label = next((p for p, c in DIFFUSION_PROFILES.items() if override(c, {"seed": seed}, "diffusion") == dcfg), None)
    cfg = as_dict(dcfg, label)
    dev = configure_torch(device, num_threads)
    write_config(dcfg, Path(out_dir) / "config.json")
    out = Path(out_dir)
    ds = TextureDataset(textures_npz)
    if ds.resolution != 256:
        raise ValueError(f"{textures_npz}: texture resolution {ds.resolution}, the prior needs 256 (Z_LR 32 x 32)")
    train_ids, held_ids = split_textures(ds)
    vals = ds.on_scalp_latents(train_ids)
    pick = np.random.default_rng(seed).choice(len(vals), min(len(vals), 200_000), replace=False)
    scale = latent_scale_of(cfg, vals[pick])
    sigma_data = estimate_sigma_data(vals[pick] / scale)
    log.info("diffusion prior: latent scale s = %.4g (%s), sigma_data = %.4g in scaled units", scale,
             cfg.get("latent_scale", "unit"), sigma_data)
    torch.manual_seed(seed)
    model = build_model(cfg, sigma_data, ds.latents.shape[1], scale).to(dev)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg["lr"], betas=tuple(cfg["betas"]), eps=cfg["eps"],
                            weight_decay=cfg["weight_decay"])
    sched = InverseLR(opt, cfg["inv_gamma"], cfg["power"], cfg["warmup"])
    ema = EMA(model, cfg["ema_decay"])
    gen = torch.Generator().manual_seed(seed)
    ckpt = CheckpointManager(out / "checkpoints" / "diffusion", cfg["checkpoint_every"], keep=3)
    guard = LossGuard(checkpoints=ckpt, every=int(cfg["log_every"]))
    info = ckpt.resume(model=model, optimizer=opt, scheduler=sched, ema=ema, generators={"batch": gen},
                       map_location=dev) if resume else None
    step = 0
    if info is not None:
        step = info["step"]
        guard.load_state_dict(info["extra"].get("guard", {}))
        log.info("resumed diffusion training from %s (step %d)", info["path"], step)
    curves = CurveLogger(out / "curves" / "diffusion.csv", out / "curves" / "diffusion.png",
                         resume_step=step if info is not None else None)
    loss_fn = EDMLoss(sigma_data)
    total = int(cfg["steps"]) if max_steps is None else min(int(cfg["steps"]), int(max_steps))
    cpu0, wall0 = time.process_time(), time.perf_counter()
    first_step = step
    model.train()
    while step < total:
        tex = train_ids[torch.randint(len(train_ids), (cfg["batch_size"],), generator=gen).numpy()]
        offs = torch.randint(0, 8, (cfg["batch_size"], 2), generator=gen).numpy()
        y, m = ds.batch(tex, offs)
        loss = loss_fn(model, model.to_diffusion(y.to(dev)), m.to(dev), generator=gen)
        guard.observe(step + 1, {"total": loss})  # checked every log_every steps, no per-step sync
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        ema.update()
        step += 1
        if step % cfg["log_every"] == 0 or step == total:
            curves.log(step, {"total": loss}, opt.param_groups[0]["lr"])
            rate = (step - first_step) / max(time.perf_counter() - wall0, 1e-9)
            log.info("diffusion step %d/%d: L_diff %.4f, lr %.2e, %.2f it/s", step, total, float(loss.detach()),
                     opt.param_groups[0]["lr"], rate)
        if ckpt.due(step) or step == total:
            ckpt.save(step, model=model, optimizer=opt, scheduler=sched, ema=ema, config=cfg,
                      generators={"batch": gen}, extra={"guard": guard.state_dict()})
    guard.flush()
    curves.plot()
    timing = {"train_wall_s": time.perf_counter() - wall0, "train_cpu_s": time.process_time() - cpu0}
    if step < int(cfg["steps"]):
        return out / "diffusion.pt"  # interrupted on purpose (max_steps); resume to finish
    final = copy.deepcopy(model)
    ema.copy_to(final)
    final.eval()
    path = out / "diffusion.pt"
    atomic_torch_save({"model": final.state_dict(), "config": cfg, "sigma_data": sigma_data, "latent_scale": scale,
                       "in_channels": int(ds.latents.shape[1]), "step": step, "seed": seed,
                       "textures": str(textures_npz), "vae": str(vae_path) if vae_path else None}, path)
    if evaluate:
        if vae_path is None:
            raise ValueError("prior/train_diffusion.py: evaluate=True needs vae_path")
        from hairlib.head.template import template_head
        from hairlib.prior.vae import load_strand_vae

        vae = load_strand_vae(vae_path, dev)
        evaluate_diffusion(final, ds, held_ids, train_ids, vae, template_head(), out, cfg, seed=seed,
                           timing=timing)
    return path


# ------------------------------------------------------------------ evaluation
#: sigma buckets of the held-out L_diff (each evaluated at its geometric mean).
SIGMA_BUCKETS = ((0.002, 0.02), (0.02, 0.1), (0.1, 0.3), (0.3, 1.0), (1.0, 3.0), (3.0, 10.0), (10.0, 80.0))


def _masked_mse(a: torch.Tensor, b: torch.Tensor, m: torch.Tensor) -> float:
    mm = m[:, None].float()
    return float(((a - b) ** 2 * mm).sum() / (mm.sum() * a.shape[1]).clamp_min(1))


@torch.no_grad()
def evaluate_diffusion(model: EDMPrecond, ds: TextureDataset, held_ids: np.ndarray, train_ids: np.ndarray, vae,
                       head, out_dir: str | Path, cfg: dict[str, Any], *, seed: int = 0,
                       timing: dict[str, float] | None = None) -> dict[str, Any]:
    """Write ``reports/diffusion_eval.{csv,md}`` and ``samples/``; returns the figures.

    Figures: held-out L_diff per sigma bucket (and of the F = 0 baseline D = c_skip x, the
    Wiener filter of Gaussian data, for comparison); denoising gain at sigma = 0.5 (MSE of
    the noisy input / MSE of D's output, on-scalp; target >= 2); realism of ``realism_samples``
    sampled hairstyles against every decoded training texture (or ``realism_references`` of them):
    1D Wasserstein distances and means of strand length, curvature and root-to-tip direction, the
    share of points inside the bust and the targets of issue #16 (:mod:`hairlib.prior.realism`).
    The first ``num_samples`` samples are written to ``samples/``.
    """
    from scipy.stats import wasserstein_distance

    from hairlib.prior.edm import edm_coefficients
    from hairlib.prior.realism import DEEP_DEPTH_M, INSIDE_MAX, realism_stats, realism_verdict
    from hairlib.prior.sampler import sample_hairstyles, strand_stats
    from hairlib.prior.textures import texture_to_random_strands
    from hairlib.synth.collision import BustCollider

    out = Path(out_dir)
    dev = next(model.parameters()).device
    gen = torch.Generator().manual_seed(seed + 12345)
    n_eval = int(cfg["eval_textures"])
    tex = held_ids[torch.randint(len(held_ids), (n_eval,), generator=gen).numpy()]
    offs = torch.randint(0, 8, (n_eval, 2), generator=gen).numpy()
    y, m = (t.to(dev) for t in ds.batch(tex, offs))
    y = model.to_diffusion(y)  # every sigma below is in the diffusion's (scaled) units
    sd = model.sigma_data
    loss = EDMLoss(sd)
    skip_only = lambda x, s: edm_coefficients(s, sd)[0].reshape(-1, 1, 1, 1).to(x) * x  # noqa: E731
    rows: list[tuple[str, str, float, float | str]] = []
    for lo, hi in SIGMA_BUCKETS:
        s = float(np.sqrt(lo * hi))
        noise = torch.randn(y.shape, generator=gen).to(dev)
        lm = float(loss.per_sample(model, y, m, torch.tensor(s), noise)[0].mean())
        lb = float(loss.per_sample(skip_only, y, m, torch.tensor(s), noise)[0].mean())
        rows.append(("held_out_L_diff", f"sigma [{lo:g}, {hi:g}] at {s:.3g}", lm, lb))
    x = y + 0.5 * torch.randn(y.shape, generator=gen).to(dev)
    mse_noisy, mse_d = _masked_mse(x, y, m), _masked_mse(model(x, 0.5), y, m)
    mse_skip = _masked_mse(skip_only(x, torch.tensor([0.5])), y, m)
    gain = mse_noisy / max(mse_d, 1e-30)
    rows += [("denoising_sigma_0.5", "mse_noisy", mse_noisy, ""), ("denoising_sigma_0.5", "mse_denoised", mse_d, mse_skip),
             ("denoising_sigma_0.5", "gain (target >= 2)", gain, mse_noisy / max(mse_skip, 1e-30))]
    t0, c0 = time.perf_counter(), time.process_time()
    n_real = max(int(cfg.get("realism_samples", cfg["num_samples"])), int(cfg["num_samples"]), 1)
    samples = sample_hairstyles(out / "samples", n_real, model=model, vae=vae, head=head,
                                in_channels=ds.latents.shape[1], num_steps=int(cfg["sample_steps"]), seed=seed,
                                device=dev, written=int(cfg["num_samples"]))
    t_sample = time.perf_counter() - t0
    c_sample = time.process_time() - c0
    # the reference is every training texture (or realism_references of them): 4 of them against 4
    # samples once read 2.9x the training length where all 108 read 1.05x
    n_ref = int(cfg.get("realism_references", 0))
    n_ref = len(train_ids) if n_ref <= 0 else min(len(train_ids), n_ref)
    ref_ids = train_ids[np.random.default_rng(seed).choice(len(train_ids), n_ref, replace=False)]
    refs = [texture_to_random_strands(ds.texture(t), ds.mask, head, None, vae, num_strands=1024,
                                      grid_resolution=ds.resolution, seed=seed * 1000 + k) for k, t in enumerate(ref_ids)]
    centre = np.asarray(head.meta.get("head_center", head.v_template.mean(0)), np.float64)
    st_s = [strand_stats(s, centre) for s in samples]
    st_r = [strand_stats(s, centre) for s in refs]
    collider = BustCollider(head.v_template, head.f)
    for key in ("length", "curvature", "dir_up", "dir_out"):
        a, b = np.concatenate([s[key] for s in st_s]), np.concatenate([s[key] for s in st_r])
        rows.append(("realism", f"{key} wasserstein", float(wasserstein_distance(a, b)), ""))
        rows.append(("realism", f"{key} mean (sample vs train)", float(a.mean()), float(b.mean())))
    real_s, real_r = realism_stats(samples, head, collider, st_s), realism_stats(refs, head, collider, st_r)
    verdict = realism_verdict(real_s, real_r)
    rows.append(("realism", "share of points 1..L-1 inside the bust (sample vs train)", real_s["inside_share"],
                 real_r["inside_share"]))
    rows.append(("realism", f"share of points 1..L-1 deeper than {DEEP_DEPTH_M * 1e3:g} mm (sample vs train)",
                 real_s["deep_share"], real_r["deep_share"]))
    rows.append(("realism", "length mean ratio (target within 0.75-1.25)", verdict["length_ratio"], ""))
    rows.append(("realism", "curvature mean ratio (target within 0.75-1.25)", verdict["curvature_ratio"], ""))
    rows.append(("realism", "hairstyles (sample vs train)", float(len(samples)), float(len(refs))))
    rows.append(("realism", "strands per sampled hairstyle (sample vs train)", float(np.mean([s.num_strands for s in samples])),
                 float(np.mean([s.num_strands for s in refs]))))
    t = dict(timing or {})
    t.update({"sample_wall_s": t_sample, "sample_cpu_s": c_sample})
    rows += [("timing", k, float(v), "") for k, v in t.items()]
    rep = out / "reports"
    rep.mkdir(parents=True, exist_ok=True)
    with open(rep / "diffusion_eval.csv", "w") as fh:
        fh.write("section,metric,value,reference\n")
        for sec, name, val, ref in rows:
            fh.write(f"{sec},\"{name}\",{val:.6g},{ref if isinstance(ref, str) else f'{ref:.6g}'}\n")
    same = " (held-out = training: a single hairstyle)" if np.array_equal(held_ids, train_ids) else ""
    md = [f"# Diffusion prior evaluation ({cfg['profile']} profile)", "",
          f"latent scale s {model.latent_scale:.4g} (codes / s are diffused; sigma in those units, "
          f"sigma = 0.5 is {0.5 * model.latent_scale:.3g} in code units); "
          f"sigma_data {sd:.4g}; {len(train_ids)} training / {len(held_ids)} held-out textures{same}; "
          f"{n_eval} held-out Z_LR; reference column = F = 0 baseline (D = c_skip x) for losses, "
          "training hairstyles for realism.", "", "| section | metric | value | reference |", "|---|---|---|---|"]
    md += [f"| {sec} | {name} | {val:.4g} | {ref if isinstance(ref, str) else f'{ref:.4g}'} |" for sec, name, val, ref in rows]
    md += ["", f"Denoising gain target (>= 2 at sigma = 0.5): {'met' if gain >= 2 else 'NOT met'}.",
           f"Realism targets (issue #16; length and curvature means within 25 % of the training set's, "
           f"points inside the bust < {100 * INSIDE_MAX:g} %): length {'met' if verdict['length_ok'] else 'NOT met'}, "
           f"curvature {'met' if verdict['curvature_ok'] else 'NOT met'}, "
           f"inside the bust {'met' if verdict['inside_ok'] else 'NOT met'}.",
           "Timings on the machine that ran it (a 2-core shared CPU for preview)."]
    (rep / "diffusion_eval.md").write_text("\n".join(md) + "\n")
    return {"rows": rows, "gain": gain, "samples": samples, "realism": {"sample": real_s, "train": real_r, **verdict}}
