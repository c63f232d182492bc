"""Stage II optimisation loop: Adam on the texture U-Net (and the renderer), MultiStep decay,
checkpoints that resume exactly, and a guard that stops on a NaN naming the step and every loss term.

L_fine = w_vol L_vol + w_chm L_chm + w_orient L_orient + w_mask L_mask + w_rgb L_rgb + w_prior L_prior
(+ w_length L_len, ours),
each term switched on or off by :class:`hairlib.fine.config.LossConfig`.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
import torch.nn as nn

from hairlib.coarse.grids import SDFGrid
from hairlib.prior.training import CheckpointManager, CurveLogger, LossGuard, TrainingDiverged
from hairlib.stage_config import config_dict

from .config import FineConfig, training_config, uses_render
from .decode import ScalpRoots, StrandDecoder, even_root_indices
from .losses import SurfaceIndex, loss_chamfer, loss_code, loss_length, loss_orient, loss_prior, loss_vol
from .texture import TextureUNet, sample_texture

log = logging.getLogger("hairlib")

#: a render loss: (step, strands (N, L, 3) metres, z_app (N, C_app)) -> {"silhouette": ..., "rgb": ...}
RenderLossFn = Callable[[int, torch.Tensor, torch.Tensor], dict]


@dataclass
class FineInputs:
    """What Stage II fits to (world frame, metres, tensors on the training device).

    Attributes:
        f_hair: hair SDF grid with the orientation field beta.
        surface_points: (K_all, 3) points of the visible surface S.
        roots: the fixed scalp roots.
        scalp_mask: (R, R) bool, texels on the scalp (for L_prior).
        unit: radius of the scene's bounding sphere, metres (the losses' length unit).
        render_loss: the L_render callable (None when no render term is on).
        render_modules: trainable modules the render loss owns (neural renderer), optimised with the texture.
        max_length: l_max of L_len, metres (None: L_len needs it and raises).
        code_init: (C_geom,) strand-VAE code that Z_geom starts from at every texel (the texture U-Net's
            output bias); None: zero, which the VAE decodes to a strand of a few centimetres. Measured on
            the straight subject with the training strands' mean code, seeds 0-2: F(3/30) 44.0 / 36.2 /
            28.2 against 38.2 / 76.5 / 63.3 from zero (strands 0.19-0.23 m against 0.185 m true;
            benchmarks/reports/fine_ablation/README.md), so None stays the default.
    """

    f_hair: SDFGrid
    surface_points: torch.Tensor
    roots: ScalpRoots
    scalp_mask: torch.Tensor
    unit: float
    render_loss: RenderLossFn | None = None
    render_modules: list[nn.Module] = field(default_factory=list)
    max_length: float | None = None
    surface_index: SurfaceIndex | None = None
    """KD-tree over S for L_orient's proximity test (built from ``surface_points`` when None)."""
    code_init: torch.Tensor | None = None

    def __post_init__(self) -> None:
        if self.surface_index is None:
            self.surface_index = SurfaceIndex(self.surface_points.detach().cpu().numpy())


class FineModel(nn.Module):
    """The trainable part: the texture U-Net (Z_geom, Z_app) and any render modules."""

    def __init__(self, cfg: FineConfig, render_modules: list[nn.Module] | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        self.texture = TextureUNet(cfg.geometry_channels + cfg.appearance_channels, cfg.unet_width, cfg.unet_levels,
                                   cfg.unet_input_resolution, cfg.texture_resolution, cfg.pe_frequencies)
        self.render = nn.ModuleList(render_modules or [])

    def textures(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Z_geom (C_geom, R, R), Z_app (C_app, R, R)."""
        t = self.texture()
        return t[: self.cfg.geometry_channels], t[self.cfg.geometry_channels:]


def _weights(cfg: FineConfig) -> dict[str, float]:
    L = cfg.losses
    w = {k: getattr(L, f"w_{k}") for k in ("vol", "chm", "orient", "silhouette", "rgb", "prior", "length")
         if getattr(L, k)}
    if L.w_code > 0:
        w["code"] = L.w_code
    return w


def compute_losses(step: int, model: FineModel, decoder: StrandDecoder, inputs: FineInputs, cfg: FineConfig,
                   D, gen: torch.Generator) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
    """Loss terms of one iteration (unweighted) and diagnostics."""
    L = cfg.losses
    Zg, Za = model.textures()
    idx = even_root_indices(inputs.roots, cfg.strands_per_iter, gen)
    strands, z = decoder(Zg, idx)
    terms: dict[str, torch.Tensor] = {}
    info: dict[str, float] = {}
    if L.w_code > 0:
        terms["code"] = loss_code(z)
    if L.vol:
        terms["vol"] = loss_vol(strands, inputs.f_hair, inputs.unit)
    if L.chm:
        K = min(cfg.chamfer_points, len(inputs.surface_points))
        pick = torch.randperm(len(inputs.surface_points), generator=gen)[:K].to(inputs.surface_points.device)
        terms["chm"] = loss_chamfer(inputs.surface_points[pick], strands, inputs.unit)
    if L.orient:
        terms["orient"], m = loss_orient(strands, inputs.f_hair, inputs.surface_index, inputs.unit, cfg.orient_threshold)
        info["orient_points"] = float(m)
    if L.length:
        if inputs.max_length is None:
            raise ValueError("fine: loss 'length' is on but FineInputs.max_length is None")
        terms["length"] = loss_length(strands, inputs.max_length, inputs.unit)
    if L.prior and step >= cfg.prior_start:
        if D is None:
            raise ValueError("fine: loss 'prior' is on but no diffusion prior was given")
        terms["prior"] = loss_prior(D, Zg, inputs.scalp_mask, cfg.prior_samples, gen)
    if uses_render(cfg) and step >= cfg.render_start:
        if inputs.render_loss is None:
            raise ValueError("fine: a render loss is on but no render_loss was given")
        z_app = sample_texture(Za, inputs.roots.subset(idx).uv.to(Za.dtype))
        rt = inputs.render_loss(step, strands, z_app)
        for k in ("silhouette", "rgb"):
            if getattr(L, k):
                terms[k] = rt[k]
    with torch.no_grad():
        info["strand_length_m"] = float((strands[:, 1:] - strands[:, :-1]).norm(dim=-1).sum(1).mean())
    return terms, info


def train_fine(inputs: FineInputs, decoder: StrandDecoder, cfg: FineConfig, run_dir: str | Path, *, D=None,
               device: torch.device | str = "cpu", resume: bool = True,
               stop_after: int | None = None) -> tuple[FineModel, dict[str, Any]]:
    """Optimise the texture for ``cfg.iterations`` steps; checkpoints and curves in ``run_dir``.

    Args:
        stop_after: stop (after checkpointing) once this many steps are done: the resume test's kill.
    Returns:
        the model and a summary (final loss terms, seconds, steps, s/iteration).
    Raises:
        TrainingDiverged: a loss term or a gradient became NaN/inf (the message names step and terms).
    """
    run = Path(run_dir)
    torch.manual_seed(cfg.seed)
    model = FineModel(cfg, inputs.render_modules).to(device)
    if inputs.code_init is not None:
        if inputs.code_init.shape != (cfg.geometry_channels,):
            raise ValueError(f"fine: code_init must be ({cfg.geometry_channels},), got {tuple(inputs.code_init.shape)}")
        with torch.no_grad():
            model.texture.head.bias[: cfg.geometry_channels] = inputs.code_init.to(model.texture.head.bias)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, milestones=list(cfg.milestones), gamma=cfg.gamma)
    gen = torch.Generator().manual_seed(cfg.seed)
    ckpt = CheckpointManager(run / "checkpoints", cfg.checkpoint_every, keep=2)
    guard = LossGuard(explode_factor=1e6, warmup=10, checkpoints=ckpt)
    start = 0
    if resume:
        state = ckpt.resume(model=model, optimizer=opt, scheduler=sched, generators={"fine": gen})
        if state is not None:
            if state["config"] and state["config"] != config_dict(training_config(cfg)):
                raise ValueError(f"{state['path']}: checkpoint of a different config; delete {run} to start afresh")
            start = int(state["step"])
            guard.load_state_dict(state["extra"].get("guard", {}))
            log.info("fine: resumed at step %d from %s", start, state["path"])
    else:
        ckpt.clear()
    curves = CurveLogger(run / "curves.csv", run / "curves.png", resume_step=start if start else None)
    weights = _weights(cfg)
    t0, terms, info = time.perf_counter(), {}, {}
    end = cfg.iterations if stop_after is None else min(cfg.iterations, max(start, int(stop_after)))
    done = start
    for step in range(start, end):
        terms, info = compute_losses(step, model, decoder, inputs, cfg, D, gen)
        total = sum(weights[k] * v for k, v in terms.items())
        values = {**{k: float(v.detach()) for k, v in terms.items()}, "total": float(total.detach())}
        guard.check(step + 1, values)
        opt.zero_grad(set_to_none=True)
        total.backward()
        bad = [n for n, p in model.named_parameters() if p.grad is not None and not torch.isfinite(p.grad).all()]
        if bad:
            raise TrainingDiverged(f"fine: non-finite gradient at step {step + 1} in {bad[:3]}; loss terms: "
                                   + ", ".join(f"{k}={v:.6g}" for k, v in values.items()))
        opt.step()
        sched.step()
        done = step + 1
        if done % cfg.log_every == 0 or done == cfg.iterations:
            curves.log(done, {**values, **info}, opt.param_groups[0]["lr"])
            log.info("fine step %d/%d: %s", done, cfg.iterations, ", ".join(f"{k}={v:.4g}" for k, v in values.items()))
        if ckpt.due(done) or done == cfg.iterations:
            ckpt.save(done, model=model, optimizer=opt, scheduler=sched, config=config_dict(training_config(cfg)),
                      generators={"fine": gen}, extra={"guard": guard.state_dict()})
    seconds = time.perf_counter() - t0
    steps_run = done - start
    try:
        curves.plot()
    except Exception as exc:  # noqa: BLE001 - a plot is never worth failing the run
        log.warning("fine: curve plot failed: %s", exc)
    summary = {"steps": int(done), "resumed_from": start,
               "seconds": round(seconds, 2), "seconds_per_iteration": round(seconds / max(steps_run, 1), 4),
               "final": {k: float(v.detach()) for k, v in terms.items()}, "info": info}
    for k, v in summary["final"].items():
        if not math.isfinite(v):
            raise TrainingDiverged(f"fine: final loss term {k} = {v}")
    return model.eval(), summary
