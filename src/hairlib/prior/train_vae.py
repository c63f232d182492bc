"""Training and evaluation of the strand VAE (supplement, "Hair strand parametric model").

Layout under ``out_dir``: ``strand_vae.pt`` (final weights, model config, resolved training
config, dataset SHA-256, timings), ``checkpoints/vae/ckpt_step{N}.pt``, ``curves/vae.{csv,png}``,
``reports/vae_eval.{csv,md}`` (held-out errors per style).

The config is a :class:`hairlib.prior.config.StrandVAEConfig` (profiles in
``hairlib.prior.config.VAE_PROFILES``; the measurements behind the preview values:
benchmarks/reports/vae_preview_profile.md). Optimiser: Adam (fused) with cosine annealing of the
learning rate (fields ``lr``, ``lr_min``; ``warmup`` linear warm-up steps; ``decay_frac``, the share
of the run the cosine spans after a constant phase; ``enc_lr_mult``, the encoder's rate over the
decoder's). The ``paper``
profile is the paper's verbatim (1e-4 -> 1e-5); ``test`` starts at 1e-3 and ``preview`` at 2e-3
(-> 1e-5, after 500 warm-up steps) so that their few thousand CPU steps converge (``test`` also
clips the gradient norm). Held-out strands are
those of every ``holdout_every``-th hairstyle (never seen in training).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch

from hairlib.device import configure_torch
from hairlib.prior.augment import augment_strands
from hairlib.prior.config import VAE_PROFILES, StrandVAEConfig
from hairlib.prior.dataset import load_strand_dataset
from hairlib.prior.training import (CheckpointManager, CurveLogger, LossGuard, StealMeter, atomic_torch_save,
                                   file_sha256)
from hairlib.prior.vae import LAMBDA_C, LAMBDA_D, LAMBDA_KL, StrandVAE, curvatures, unit_tangents
from hairlib.stage_config import config_dict, override, write_config

log = logging.getLogger("hairlib.prior")

def vae_config(profile: str, overrides: dict[str, Any] | None = None) -> StrandVAEConfig:
    """The ``profile``'s :class:`StrandVAEConfig` with ``overrides`` (field names) applied.

    Raises:
        ValueError: unknown profile (naming config key ``profile``) or a bad override.
    """
    if profile not in VAE_PROFILES:
        raise ValueError(f"config key 'profile': unknown profile {profile!r}; choose one of {sorted(VAE_PROFILES)}")
    return override(VAE_PROFILES[profile], overrides, "strand_vae")


def split_holdout(hairstyle: np.ndarray, every: int) -> tuple[np.ndarray, np.ndarray]:
    """(train_idx, heldout_idx) strand indices: held-out = hairstyles h with h % every == every - 1."""
    held = (np.asarray(hairstyle) % int(every)) == int(every) - 1
    return np.flatnonzero(~held), np.flatnonzero(held)


# --------------------------------------------------------------------- eval
@torch.no_grad()
def evaluate_strand_vae(model: StrandVAE, held_out: np.ndarray, styles: np.ndarray, out_dir: str | Path | None = None,
                        batch: int = 2048, name: str = "vae_eval") -> pd.DataFrame:
    """Reconstruction errors of (N, L, 3) held-out aligned strands (metres) with z = z_mu, per style.

    Columns: style, strands, point_mean_mm (mean ||p^_l - p_l||), point_p95_mm (95th
    percentile of the per-point errors), orient_deg (mean angle between b^_l and b_l),
    curv_err (mean |g^_l - g_l|, unit-free); one row per style and an "all" row. With
    ``out_dir`` also written to ``out_dir/reports/{name}.csv`` and ``.md``.
    """
    arr = np.asarray(held_out, dtype=np.float32)
    styles = np.asarray(styles).astype(str)
    if arr.ndim != 3 or len(styles) != len(arr):
        raise ValueError(f"prior/train_vae.py: held_out {arr.shape} and styles {styles.shape} do not match")
    was_training = model.training
    model.eval()
    dev = next(model.parameters()).device
    pt, ang, cur = [], [], []
    for a in range(0, len(arr), batch):
        x = torch.from_numpy(arr[a:a + batch]).to(dev)
        x = x - x[:, :1]
        y = model(x, sample=False)[0]
        pt.append(torch.linalg.norm(y - x, dim=-1).cpu().numpy() * 1000.0)
        cos = (unit_tangents(y) * unit_tangents(x)).sum(-1).clamp(-1, 1)
        ang.append(torch.rad2deg(torch.acos(cos)).cpu().numpy())
        cur.append((curvatures(y) - curvatures(x)).abs().cpu().numpy())
    model.train(was_training)
    pt, ang, cur = np.concatenate(pt), np.concatenate(ang), np.concatenate(cur)
    rows = []
    for st in [*sorted(set(styles)), "all"]:
        m = np.ones(len(styles), bool) if st == "all" else styles == st
        rows.append({"style": st, "strands": int(m.sum()), "point_mean_mm": float(pt[m].mean()),
                     "point_p95_mm": float(np.percentile(pt[m], 95)), "orient_deg": float(ang[m].mean()),
                     "curv_err": float(cur[m].mean())})
    df = pd.DataFrame(rows)
    if out_dir is not None:
        rep = Path(out_dir) / "reports"
        rep.mkdir(parents=True, exist_ok=True)
        df.to_csv(rep / f"{name}.csv", index=False)
        (rep / f"{name}.md").write_text(_markdown(df))
    return df


def _markdown(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    fmt = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)  # noqa: E731
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines) + "\n"


# -------------------------------------------------------------------- train
def _lr_factor(steps: int, warmup: int, lr: float, lr_min: float, decay_frac: float = 1.0) -> Callable[[int], float]:
    """LambdaLR factor: linear warm-up over ``warmup`` steps, the learning rate ``lr`` held until the last
    ``decay_frac`` of the ``steps``, then cosine annealing lr -> lr_min at ``steps`` (decay_frac = 1:
    plain cosine annealing over the whole run)."""
    t0 = steps * (1.0 - min(max(decay_frac, 0.0), 1.0))

    def factor(t: int) -> float:
        u = min(max(t - t0, 0.0) / max(steps - t0, 1e-9), 1.0)
        cos = lr_min + (lr - lr_min) * 0.5 * (1.0 + math.cos(math.pi * u))
        return (cos / lr) * (min(1.0, (t + 1) / warmup) if warmup > 0 else 1.0)
    return factor


def make_optimizer(model: StrandVAE, cfg: StrandVAEConfig, device: torch.device) -> torch.optim.Adam:
    """Adam over the encoder (lr x ``enc_lr_mult``) and decoder (lr) groups of ``cfg``.

    Fused (one kernel per parameter group; ~4 % faster steps on the 2-core CPU, same update) on CPU and CUDA.
    """
    groups = [{"params": model.encoder.parameters(), "lr": cfg.lr * cfg.enc_lr_mult},
              {"params": model.decoder.parameters(), "lr": cfg.lr}]
    return torch.optim.Adam(groups, lr=cfg.lr, fused=device.type in ("cpu", "cuda"))


def loss_weights(cfg: StrandVAEConfig) -> dict[str, float]:
    """The lambda weights of ``model.loss``: the paper's, lambda_c = 0 without ``with_curvature``."""
    return {"lambda_d": LAMBDA_D, "lambda_c": LAMBDA_C if cfg.with_curvature else 0.0, "lambda_kl": LAMBDA_KL}


def make_loss(model: StrandVAE, cfg: StrandVAEConfig) -> Callable[[torch.Tensor], dict[str, torch.Tensor]]:
    """The training loss of ``cfg``: ``model.loss`` with :func:`loss_weights`, (B, L, 3) metre strands
    -> dict of terms.

    With ``cfg.compile`` the loss (forward and backward) goes through ``torch.compile``
    (Inductor's fused C++ kernels on the CPU: 26.3 against 21.3 preview it/s on the 2-core CPU; about
    40 s to compile with a cold cache, 2-3 s from Inductor's cache). A compile failure raises
    RuntimeError naming the key.
    """
    weights = loss_weights(cfg)

    def loss(x: torch.Tensor) -> dict[str, torch.Tensor]:
        return model.loss(x, **weights)

    if not cfg.compile:
        return loss
    compiled = torch.compile(loss)
    first = [True]

    def checked(x: torch.Tensor) -> dict[str, torch.Tensor]:
        if not first[0]:
            return compiled(x)
        t0 = time.perf_counter()
        try:
            out = compiled(x)
        except Exception as exc:  # noqa: BLE001 -- re-raised with the config key to change
            raise RuntimeError(f"config key 'strand_vae.compile': torch.compile of the strand VAE loss failed "
                               f"({type(exc).__name__}: {exc}); set compile to false to train eagerly") from exc
        first[0] = False
        log.info("strand VAE: loss compiled (torch.compile, first call) in %.1f s", time.perf_counter() - t0)
        return out
    return checked


def train_strand_vae(dataset_npz: str | Path, out_dir: str | Path, *, config: StrandVAEConfig | None = None,
                     profile: str = "preview", device: Any = "auto", threads: int | None = None,
                     seed: int | None = None, resume: bool = True, with_curvature: bool | None = None,
                     overrides: dict[str, Any] | None = None) -> Path:
    """Train the strand VAE on ``dataset_npz`` and write ``out_dir/strand_vae.pt`` (returned) and
    ``out_dir/config.json`` (the resolved config).

    Args:
        config: the resolved config (rule ``strand_vae``); None: the ``profile``'s
            (:data:`hairlib.prior.config.VAE_PROFILES`).
        device: config key ``device`` or a ``torch.device``.
        threads: torch CPU threads (the rule's ``threads``); None leaves torch's setting.
        seed, with_curvature: replace the config's fields when given.
        resume: continue from the newest checkpoint in ``out_dir/checkpoints/vae``.
        overrides: fields to replace (e.g. ``{"steps": 10}``).
    """
    cfg = config if config is not None else vae_config(profile)
    extra_fields = {k: v for k, v in (("seed", seed), ("with_curvature", with_curvature)) if v is not None}
    cfg = override(cfg, {**(overrides or {}), **extra_fields}, "strand_vae")
    seed = int(cfg.seed)
    dataset_npz, out_dir = Path(dataset_npz), Path(out_dir)
    dev = configure_torch(device, threads)
    data = load_strand_dataset(dataset_npz)
    # what a checkpoint must match to be resumed: the config, the loss weights, the data
    ck_cfg = {**config_dict(cfg), **loss_weights(cfg), "dataset_sha256": file_sha256(dataset_npz)}
    train_idx, held_idx = split_holdout(data["hairstyle"], cfg.holdout_every)
    if len(train_idx) == 0:
        raise ValueError(f"{dataset_npz}: no training strands after holding out every {cfg.holdout_every}th hairstyle")
    train = data["strands"][train_idx].astype(np.float32)
    aug_cfg = cfg.augment
    write_config(cfg, out_dir / "config.json")

    torch.manual_seed(seed)
    np.random.seed(seed)
    rng = np.random.default_rng(seed)
    model = StrandVAE({**asdict(cfg.model), "num_points": train.shape[1]}).to(dev)
    opt = make_optimizer(model, cfg, dev)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, _lr_factor(int(cfg.steps), int(cfg.warmup), float(cfg.lr),
                                                              float(cfg.lr_min), float(cfg.decay_frac)))
    loss_fn = make_loss(model, cfg)
    ckpt = CheckpointManager(out_dir / "checkpoints" / "vae", cfg.ckpt_every, cfg.keep)
    guard = LossGuard(checkpoints=ckpt, every=cfg.guard_every)
    start, wall_done, cpu_done = 0, 0.0, 0.0
    if not resume and ckpt.clear():
        log.info("strand VAE: resume=False, removed old checkpoints in %s", ckpt.directory)
    if resume:
        info = ckpt.resume(model=model, optimizer=opt, scheduler=sched, generators={"batch": rng}, map_location=dev)
        if info is not None:
            diff = sorted(k for k in set(ck_cfg) | set(info["config"]) if ck_cfg.get(k) != info["config"].get(k))
            if diff:
                raise ValueError(f"{info['path']}: checkpoint config differs from this run in keys {diff}; "
                                 "use resume=False or another out_dir")
            start = info["step"]
            guard.load_state_dict(info["extra"].get("guard", {}))
            wall_done, cpu_done = info["extra"].get("wall_s", 0.0), info["extra"].get("cpu_s", 0.0)
            log.info("strand VAE: resumed from %s at step %d", info["path"], start)
    curves = CurveLogger(out_dir / "curves" / "vae.csv", out_dir / "curves" / "vae.png",
                         resume_step=start if start > 0 else None)
    steps, bs = int(cfg.steps), int(cfg.batch)
    every_log = max(1, steps // 20)
    model.train()
    t0, c0, t_last = time.perf_counter(), time.process_time(), time.perf_counter()
    steal = StealMeter()
    for step in range(start, steps):
        batch = train[rng.integers(0, len(train), bs)]
        use = rng.random(bs) < cfg.aug_prob
        if use.any():
            batch[use] = augment_strands(batch[use], rng, aug_cfg)
        x = torch.from_numpy(batch).to(dev)
        terms = loss_fn(x)
        guard.observe(step + 1, terms)  # checked every cfg.guard_every steps, no per-step sync
        opt.zero_grad(set_to_none=True)
        terms["total"].backward()
        if cfg.grad_clip:
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        opt.step()
        lr = opt.param_groups[-1]["lr"]  # the base rate (the decoder's)
        sched.step()
        done = step + 1
        if done % max(1, min(every_log, 50)) == 0 or done == steps:
            curves.log(done, {k: v.item() for k, v in terms.items()}, lr)
        if done % every_log == 0 or done == steps:
            now = time.perf_counter()
            log.info("strand VAE: step %d/%d (%.0f%%) total %.4g pos %.4g dir %.4g curv %.4g kl %.4g lr %.2e, %.2f it/s",
                     done, steps, 100 * done / steps, *(terms[k].item() for k in ("total", "pos", "dir", "curv", "kl")),
                     lr, every_log / max(now - t_last, 1e-9))
            t_last = now
        if ckpt.due(done) or done == steps:
            extra = {"guard": guard.state_dict(), "wall_s": wall_done + time.perf_counter() - t0,
                     "cpu_s": cpu_done + time.process_time() - c0}
            ckpt.save(done, model=model, optimizer=opt, scheduler=sched, config=ck_cfg, generators={"batch": rng},
                      extra=extra)
            curves.plot()
    wall = wall_done + time.perf_counter() - t0
    cpu = cpu_done + time.process_time() - c0
    stolen = steal.share()
    model.eval()
    guard.flush()
    out = atomic_torch_save({"model": model.state_dict(), "model_config": model.config, "config": ck_cfg,
                             "dataset_sha256": ck_cfg["dataset_sha256"], "steps": steps,
                             "train_wall_s": wall, "train_cpu_s": cpu, "cpu_steal_share": stolen},
                            out_dir / "strand_vae.pt")
    log.info("strand VAE: %d steps in %.1f s wall, %.1f s CPU -> %s (this process's part: %s of the machine's CPU "
             "time stolen by its hypervisor)", steps, wall, cpu, out, "n/a" if stolen is None else f"{100 * stolen:.1f} %")
    if len(held_idx):
        names = data["style_names"][data["style"][held_idx]]
        df = evaluate_strand_vae(model, data["strands"][held_idx], names, out_dir)
        log.info("strand VAE held-out errors:\n%s", df.to_string(index=False))
    return out


def run_curvature_ablation(dataset_npz: str | Path, out_dir: str | Path, *, profile: str = "preview",
                           device: Any = "auto", seed: int = 0, resume: bool = True,
                           threads: int | None = None) -> pd.DataFrame:
    """Train with and without the curvature term (``out_dir/with_curv``, ``out_dir/no_curv``);
    returns and writes ``out_dir/reports/vae_ablation.{csv,md}`` (held-out errors side by side)."""
    out_dir = Path(out_dir)
    tables = []
    for tag, flag in (("with_curv", True), ("no_curv", False)):
        train_strand_vae(dataset_npz, out_dir / tag, profile=profile, device=device, seed=seed, resume=resume,
                         with_curvature=flag, threads=threads)
        df = pd.read_csv(out_dir / tag / "reports" / "vae_eval.csv")
        df.insert(0, "lambda_c", LAMBDA_C if flag else 0.0)
        tables.append(df)
    both = pd.concat(tables, ignore_index=True)
    rep = out_dir / "reports"
    rep.mkdir(parents=True, exist_ok=True)
    both.to_csv(rep / "vae_ablation.csv", index=False)
    (rep / "vae_ablation.md").write_text(_markdown(both))
    return both
