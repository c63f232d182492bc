"""Stage I training loop: ray batches, the losses, coarse-to-fine grids, camera refinement,
checkpoints (resumable to the same result), the NaN guard and progress lines.

A run folder (``run_dir``) keeps ``checkpoints/ckpt_step{N}.pt``; a rerun with the same key resumes
from the newest one and ends where an uninterrupted run ends (every random draw comes from one
``torch.Generator`` saved in the checkpoint).
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from hairlib.geometry.rays import near_far_sphere, pixel_rays
from hairlib.prior.training import CheckpointManager, LossGuard

from .config import CoarseConfig
from .data import CoarseData
from .fields_mlp import build_fields
from .losses import color_loss, dir_loss, eikonal_loss, head_loss, mask_loss, projected_angle
from .refine import PoseCorrection
from .renderer import render_rays
from .sampler import hull_interval, sphere_trace

log = logging.getLogger("hairlib.coarse")

LOSS_TERMS = ("total", "color", "mask", "eikonal", "head", "dir", "tv")


def lr_factor(step: int, cfg: CoarseConfig) -> float:
    """Linear warm-up over ``warmup`` steps, then cosine decay to ``lr_final`` (NeuS's schedule)."""
    if step < cfg.warmup:
        return (step + 1) / cfg.warmup
    progress = (step - cfg.warmup) / max(cfg.iterations - cfg.warmup, 1)
    return cfg.lr_final + (1 - cfg.lr_final) * 0.5 * (1 + math.cos(math.pi * min(progress, 1.0)))


def lookup_bool(grid: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """Nearest lookup of a (M, M, M) bool grid over [-1, 1]^3 at x (N, 3) -> (N,) bool (False outside)."""
    g = x.flip(-1).reshape(1, -1, 1, 1, 3)
    v = F.grid_sample(grid[None, None].float(), g, mode="nearest", padding_mode="zeros", align_corners=True)
    return v.reshape(-1) > 0.5


def ray_bounds(data: CoarseData, o: torch.Tensor, d: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """near, far (R,) inside the unit sphere and the visual hull; hit (R,) bool."""
    near, far, hit = near_far_sphere(o, d, torch.zeros(3, device=o.device), 1.0, min_near=0.05)
    n2, f2, h2 = hull_interval(data.hull, o, d, near, far)
    return n2, f2, hit & h2


class CoarseTrainer:
    """Trains f_hair, f_bust, beta and the colour field on ``data`` (unit frame) under ``cfg``."""

    def __init__(self, data: CoarseData, cfg: CoarseConfig, run_dir: str | Path, device: torch.device) -> None:
        self.data, self.cfg, self.device = data, cfg, device
        self.run_dir = Path(run_dir)
        torch.manual_seed(cfg.seed)
        self.fields = build_fields(cfg).to(device)
        if cfg.backend == "grid" and cfg.bust_init == "head":
            if data.head_sdf is None:
                raise ValueError("coarse: bust_init 'head' needs CoarseData.head_sdf (load_coarse_data builds it)")
            self.fields.init_bust(data.head_sdf)  # type: ignore[operator]
        self.pose = PoseCorrection(len(data.cams)).to(device)
        self.model = nn.ModuleDict({"fields": self.fields, "pose": self.pose})
        self.gen = torch.Generator(device=device)
        self.gen.manual_seed(cfg.seed)
        self.ckpt = CheckpointManager(self.run_dir / "checkpoints", cfg.checkpoint_every, keep=2)
        self.guard = LossGuard(explode_factor=1e3, warmup=20, checkpoints=self.ckpt)
        self.curve: list[dict[str, float]] = []
        self.step = 0
        self._build_optimizer()

    # ------------------------------------------------------------------ set-up
    def _build_optimizer(self) -> None:
        groups = self.fields.param_groups(self.cfg.lr, self.cfg.lr_grid)
        groups.append({"params": list(self.pose.parameters()), "lr": self.cfg.lr_pose, "base_lr": self.cfg.lr_pose,
                       "pose": True})
        # fused Adam (one kernel over all tensors; CPU and CUDA) where this torch build has it
        kw = {"fused": True} if self.device.type in ("cpu", "cuda") else {}
        self.opt = torch.optim.Adam(groups, betas=(0.9, 0.99), eps=1e-15, **kw)

    def _set_resolution(self, step: int) -> None:
        if self.cfg.backend == "grid" and self.fields.set_resolution(self.cfg.grid_res_at(step)):  # type: ignore[attr-defined]
            log.info("coarse: step %d: SDF grids now %d^3", step, self.fields.resolution)  # type: ignore[attr-defined]
            self._build_optimizer()

    def resume(self) -> int:
        """Restore the newest checkpoint of the run folder, if any; returns the steps already done."""
        latest = self.ckpt.latest()
        if latest is None:
            return 0
        done = int(latest.stem.split("step")[1])
        if self.cfg.backend == "grid":
            self.fields.set_resolution(self.cfg.grid_res_at(max(done - 1, 0)))  # type: ignore[attr-defined]
            self._build_optimizer()
        info = self.ckpt.resume(model=self.model, optimizer=self.opt, generators={"rays": self.gen},
                                map_location=self.device)
        assert info is not None
        self.guard.load_state_dict(info["extra"].get("guard", {}))
        self.curve = list(info["extra"].get("curve", []))
        self.step = info["step"]
        self.fields.s_floor = self.cfg.s_floor_at(max(self.step - 1, 0))
        log.info("coarse: resumed from %s (step %d of %d)", info["path"], self.step, self.cfg.iterations)
        return self.step

    def cameras(self):
        """The training cameras, with the pose corrections when refinement is on."""
        return self.pose(self.data.cams) if self.cfg.refine_cameras else self.data.cams

    # ------------------------------------------------------------------ one step
    def _batch(self) -> tuple[torch.Tensor, torch.Tensor]:
        cfg, d = self.cfg, self.data
        train = torch.as_tensor(d.train, device=self.device)
        k = cfg.images_per_batch
        perm = torch.randperm(len(train) * ((k + len(train) - 1) // len(train)), generator=self.gen,
                              device=self.device) % len(train)
        views = train[perm[:k]].repeat_interleave(cfg.rays_per_image)
        H, W = d.rgb.shape[1:3]
        r = torch.rand(views.numel(), 2, generator=self.gen, device=self.device)
        ij = torch.stack([(r[:, 0] * H).long().clamp_max(H - 1), (r[:, 1] * W).long().clamp_max(W - 1)], -1)
        return views, ij

    def losses(self, step: int) -> dict[str, torch.Tensor]:
        """All loss terms of one step (weighted total under ``total``)."""
        cfg, d = self.cfg, self.data
        self.fields.prepare()
        cams = self.cameras()
        views, ij = self._batch()
        o, dirs = pixel_rays(cams, views, ij.flip(-1).to(cams.K.dtype))
        near, far, hit = ray_bounds(d, o, dirs)
        jitter = torch.rand(int(hit.sum()), cfg.n_samples, generator=self.gen, device=self.device)
        cos_ratio = min(1.0, step / cfg.cos_anneal) if cfg.cos_anneal > 0 else 1.0
        vi, ii, jj = views[hit], ij[hit, 0], ij[hit, 1]
        out = render_rays(self.fields, o[hit], dirs[hit], near[hit], far[hit], n_samples=cfg.n_samples,
                          n_importance=cfg.n_importance, up_sample_steps=cfg.up_sample_steps, cos_ratio=cos_ratio,
                          jitter=jitter, keep_samples=True)
        m_hair, m_person = d.hair[vi, ii, jj], d.person[vi, ii, jj]
        L: dict[str, torch.Tensor] = {}
        L["color"] = color_loss(out["rgb"], d.rgb[vi, ii, jj], m_person)
        L["mask"] = mask_loss(out["hair"], out["bust"], m_hair, m_person)
        # head prior: surface samples, and the ray samples split by the head mesh
        K = cfg.head_samples
        sel = torch.randint(0, d.head_pts.shape[0], (K,), generator=self.gen, device=self.device)
        sb, gb = self.fields.bust_sdf_and_grad(d.head_pts[sel])
        pts = out["pts"].reshape(-1, 3)
        inside = lookup_bool(d.head_inside, pts)
        L["head"] = head_loss(sb, gb, d.head_normals[sel], out["sdf_bust"].reshape(-1)[~inside],
                              out["alpha_hair"].reshape(-1)[inside], cfg.head_gamma)
        L["eikonal"] = eikonal_loss(out["grad_hair"], out["grad_bust"], gb)
        L["dir"] = self._dir_loss(cams, vi, ii, jj, o[hit], dirs[hit], near[hit], far[hit]) \
            if step >= int(cfg.dir_start * cfg.iterations) else torch.zeros((), device=self.device)
        reg = self.fields.regularisers()
        zero = torch.zeros((), device=self.device)
        L["tv"] = reg.get("tv", zero)
        L["total"] = (cfg.w_color * L["color"] + cfg.w_mask * L["mask"] + cfg.w_eikonal * L["eikonal"]
                      + cfg.w_head * L["head"] + cfg.w_dir * L["dir"] + cfg.w_tv * reg.get("tv_hair", zero)
                      + cfg.w_tv_bust * reg.get("tv_bust", zero))
        return {k: L[k] for k in LOSS_TERMS}

    def _dir_loss(self, cams, vi, ii, jj, o, dirs, near, far) -> torch.Tensor:
        d, cfg = self.data, self.cfg
        w = d.hair[vi, ii, jj] * d.conf[vi, ii, jj]
        sel = w > 0
        if not bool(sel.any()):
            return torch.zeros((), device=self.device)
        x, ok = sphere_trace(lambda p: self.fields.sdf(p)[0], o[sel], dirs[sel], near[sel], far[sel],
                             cfg.sphere_trace_steps)
        if not bool(ok.any()):
            return torch.zeros((), device=self.device)
        x = x[ok]
        views = vi[sel][ok]
        pred = projected_angle(cams, views, x.detach(), self.fields.beta_at(x.detach()))
        return dir_loss(pred, d.angle[vi, ii, jj][sel][ok], w[sel][ok])

    def train_step(self) -> dict[str, float]:
        """One optimisation step (``self.step`` -> ``self.step + 1``); raises TrainingDiverged on NaN."""
        cfg, step = self.cfg, self.step
        self._set_resolution(step)
        self.fields.s_floor = cfg.s_floor_at(step)
        f = lr_factor(step, cfg)
        for g in self.opt.param_groups:
            g["lr"] = g["base_lr"] * (f if not g.get("pose") else float(step < cfg.refine_until * cfg.iterations))
        L = self.losses(step)
        self.guard.check(step, L)
        self.opt.zero_grad(set_to_none=True)
        L["total"].backward()
        if not cfg.refine_cameras:
            self.pose.zero_grad(set_to_none=True)
        self.opt.step()
        self.step = step + 1
        return {k: float(v.detach()) for k, v in L.items()}

    # ------------------------------------------------------------------ the loop
    def train(self, stop_after: int | None = None, on_log=None) -> dict:
        """Run to ``cfg.iterations`` (or stop after ``stop_after`` steps, for tests); checkpoints on
        schedule and at the end. ``on_log(step)`` is called at every progress line."""
        cfg = self.cfg
        self.resume()
        t0, s0 = time.perf_counter(), self.step
        end = cfg.iterations if stop_after is None else min(cfg.iterations, stop_after)
        while self.step < end:
            vals = self.train_step()
            if self.step % cfg.log_every == 0 or self.step == cfg.iterations:
                el = time.perf_counter() - t0
                rate = (self.step - s0) / max(el, 1e-9)
                eta = (cfg.iterations - self.step) / max(rate, 1e-9)
                self.curve.append({"step": self.step, **{k: round(v, 6) for k, v in vals.items()},
                                   "inv_s": round(float(self.fields.inv_s().detach()), 3), "time_s": round(el, 2)})
                log.info("coarse: step %d/%d %s s=%.1f | %.2f it/s, %d rays/s, ETA %.0f s", self.step, cfg.iterations,
                         " ".join(f"{k}={v:.4g}" for k, v in vals.items()), float(self.fields.inv_s().detach()), rate,
                         rate * cfg.rays_per_step, eta)
                if on_log is not None:
                    on_log(self.step)
            if self.ckpt.due(self.step) or self.step == cfg.iterations:
                self.save()
        return {"steps": self.step, "curve": self.curve}

    def save(self) -> Path:
        return self.ckpt.save(self.step, model=self.model, optimizer=self.opt, generators={"rays": self.gen},
                              extra={"guard": self.guard.state_dict(), "curve": self.curve,
                                     "grid_res": getattr(self.fields, "resolution", None)})
