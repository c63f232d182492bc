"""Shared training utilities: checkpoint/resume equality, LossGuard, CurveLogger, EMA."""

from __future__ import annotations

import random

import numpy as np
import pytest
import torch

from hairlib.prior.training import EMA, CheckpointManager, CurveLogger, LossGuard, TrainingDiverged


def _objects(seed: int = 0):
    torch.manual_seed(seed)
    random.seed(seed)
    np.random.seed(seed)
    model = torch.nn.Sequential(torch.nn.Linear(4, 16), torch.nn.Dropout(0.2), torch.nn.Tanh(), torch.nn.Linear(16, 1))
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=20, eta_min=1e-3)
    ema = EMA(model, decay=0.9)
    gen = torch.Generator().manual_seed(seed + 1)
    nprng = np.random.default_rng(seed + 2)
    return model, opt, sched, ema, gen, nprng


def _train(start: int, stop: int, model, opt, sched, ema, gen, nprng, ckpt: CheckpointManager | None, guard=None):
    x_all = torch.linspace(-1, 1, 64 * 4).reshape(64, 4)
    y_all = torch.sin(3 * x_all.sum(1, keepdim=True))
    loss = None
    for step in range(start, stop):
        idx = torch.randint(0, 64, (8,), generator=gen)  # named generator
        noise = torch.randn(8, 1) * 0.01 + float(nprng.normal() + np.random.rand()) * 1e-3 + random.random() * 1e-3  # global RNGs
        loss = ((model(x_all[idx]) - y_all[idx] - noise) ** 2).mean()  # dropout uses torch's global RNG
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        ema.update()
        if guard is not None:
            guard.check(step + 1, {"total": loss.item()})
        if ckpt is not None and ckpt.due(step + 1):
            ckpt.save(step + 1, model=model, optimizer=opt, scheduler=sched, ema=ema, config={"lr": 1e-2},
                      generators={"batch": gen, "np": nprng})
    return loss


def test_resume_matches_uninterrupted_run(tmp_path):
    objs = _objects()
    _train(0, 20, *objs, ckpt=None)
    ref = [p.detach().clone() for p in objs[0].parameters()]
    ref_ema = {k: v.clone() for k, v in objs[3].shadow.items()}

    a = _objects()
    ck = CheckpointManager(tmp_path / "ck", every_steps=5, keep=2)
    _train(0, 10, *a, ckpt=ck)
    _train(10, 13, *a, ckpt=None)  # progress after the last checkpoint, lost at the "kill"
    assert [p.name for p in sorted((tmp_path / "ck").iterdir())] == ["ckpt_step10.pt", "ckpt_step5.pt"]

    b = _objects(seed=123)  # fresh objects, different init and RNG state: resume must overwrite all
    torch.manual_seed(999)
    ck2 = CheckpointManager(tmp_path / "ck", every_steps=5, keep=2)
    info = ck2.resume(model=b[0], optimizer=b[1], scheduler=b[2], ema=b[3], generators={"batch": b[4], "np": b[5]})
    assert info["step"] == 10 and info["config"] == {"lr": 1e-2}
    _train(info["step"], 20, *b, ckpt=ck2)
    for p, q in zip(ref, b[0].parameters()):
        assert torch.allclose(p, q, atol=1e-6, rtol=0)
    for k, v in ref_ema.items():
        assert torch.allclose(v, b[3].shadow[k], atol=1e-6, rtol=0)
    assert b[2].get_last_lr() == objs[2].get_last_lr()


def test_resume_without_checkpoint_and_missing_parts(tmp_path):
    model, opt, sched, ema, gen, nprng = _objects()
    ck = CheckpointManager(tmp_path / "none", every_steps=3)
    assert ck.resume(model=model, optimizer=opt) is None
    ck.save(3, model=model, optimizer=opt)
    with pytest.raises(ValueError, match="no ema state"):
        ck.resume(model=model, optimizer=opt, ema=ema)
    with pytest.raises(ValueError, match="generator 'batch'"):
        ck.resume(model=model, optimizer=opt, generators={"batch": gen})
    (tmp_path / "none" / "ckpt_step9.pt").write_bytes(b"garbage")
    with pytest.raises(ValueError, match="ckpt_step9.pt"):
        ck.resume(model=model, optimizer=opt)
    with pytest.raises(ValueError, match="every_steps"):
        CheckpointManager(tmp_path, every_steps=0)


def test_loss_guard_nan_names_step_terms_and_checkpoint(tmp_path):
    model, opt, *_ = _objects()
    ck = CheckpointManager(tmp_path / "ck", every_steps=1)
    path = ck.save(7, model=model, optimizer=opt)
    guard = LossGuard(checkpoints=ck)
    guard.check(7, {"total": 1.0, "kl": 0.1})
    with pytest.raises(TrainingDiverged) as err:
        guard.check(8, {"total": float("nan"), "kl": 0.25})
    msg = str(err.value)
    assert "step 8" in msg and "kl=0.25" in msg and "total=nan" in msg and str(path) in msg


def test_loss_guard_explosion_after_warmup():
    guard = LossGuard(explode_factor=10.0, window=10, warmup=5)
    guard.check(1, {"total": 1000.0})  # large early values are fine (no median yet)
    for s in range(2, 12):
        guard.check(s, {"total": 1.0 + 0.01 * s})
    guard.check(12, {"total": 5.0})  # below 10 x median
    with pytest.raises(TrainingDiverged, match=r"step 13.*exceeds 10 x running median.*last good checkpoint: none"):
        guard.check(13, {"total": 50.0})
    with pytest.raises(TrainingDiverged, match="non-finite loss term"):
        LossGuard().check(1, {"total": torch.tensor(float("inf"))})


def test_curve_logger_csv_png_and_resume(tmp_path):
    log = CurveLogger(tmp_path / "c" / "vae.csv", tmp_path / "c" / "vae.png")
    for s in range(1, 6):
        log.log(s, {"total": 1.0 / s, "kl": torch.tensor(0.1)}, lr=1e-3)
    png = log.plot()
    assert png.stat().st_size > 1000 and png.read_bytes()[:4] == b"\x89PNG"
    data = log.read()
    assert list(data["step"]) == [1, 2, 3, 4, 5] and np.allclose(data["total"], 1.0 / np.arange(1, 6))
    assert np.all(np.diff(data["time_s"]) >= 0)
    with pytest.raises(ValueError, match="not among the CSV columns"):
        log.log(6, {"total": 1.0, "other": 2.0}, lr=1e-3)
    resumed = CurveLogger(tmp_path / "c" / "vae.csv", tmp_path / "c" / "vae.png", resume_step=3)
    resumed.log(4, {"total": 9.0, "kl": 0.0}, lr=1e-4)
    data = resumed.read()
    assert list(data["step"]) == [1, 2, 3, 4] and data["total"][-1] == 9.0
    fresh = CurveLogger(tmp_path / "c" / "vae.csv", tmp_path / "c" / "vae.png")
    assert fresh.read() == {}


@pytest.mark.parametrize("compiled", [False, True], ids=["eager", "compiled"])
def test_train_strand_vae_killed_and_resumed_matches(tmp_path, monkeypatch, compiled):
    """A VAE run killed after its step-3 checkpoint and resumed ends with the same weights, eager or
    with the loss through torch.compile (the preview profile's ``compile``; its sampling noise too)."""
    from hairlib.prior import train_vae
    from hairlib.prior.dataset import build_strand_dataset
    from hairlib.prior.vae import load_strand_vae

    old = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        ds = build_strand_dataset(tmp_path / "ds.npz", num_hairstyles=3, strands_per_hairstyle=8, seed=0)
        kw = dict(profile="test", device="cpu", seed=3, overrides={"steps": 6, "ckpt_every": 3, "batch": 16,
                                                                    "compile": compiled})
        ref = load_strand_vae(train_vae.train_strand_vae(ds, tmp_path / "a", **kw))

        real_check = LossGuard.check

        def killing_check(self, step, losses):
            if step == 5:
                raise KeyboardInterrupt("simulated kill")
            return real_check(self, step, losses)

        monkeypatch.setattr(LossGuard, "check", killing_check)
        with pytest.raises(KeyboardInterrupt):
            train_vae.train_strand_vae(ds, tmp_path / "b", **kw)
        monkeypatch.setattr(LossGuard, "check", real_check)
        assert not (tmp_path / "b" / "strand_vae.pt").exists()
        got = load_strand_vae(train_vae.train_strand_vae(ds, tmp_path / "b", **kw))
    finally:
        torch.set_num_threads(old)
    for (k, p), q in zip(ref.state_dict().items(), got.state_dict().values()):
        assert torch.allclose(p, q, atol=1e-6, rtol=0), k
    rows = CurveLogger(tmp_path / "b" / "curves" / "vae.csv", tmp_path / "b" / "x.png", resume_step=10**9).read()
    assert list(rows["step"]) == sorted(set(rows["step"]))  # no duplicated rows after the resume


def test_steal_meter_share_from_proc_stat(tmp_path):
    from hairlib.prior.training import StealMeter

    stat = tmp_path / "stat"
    # user nice system idle iowait irq softirq steal guest guest_nice
    stat.write_text("cpu  100 0 20 300 0 0 0 80 0 0\ncpu0 50 0 10 150 0 0 0 40 0 0\n")
    meter = StealMeter(str(stat))
    assert meter.share() is None  # no time has passed
    stat.write_text("cpu  160 0 30 320 0 0 0 110 0 0\n")  # +60 user +10 system +20 idle +30 steal
    assert meter.share() == pytest.approx(30 / 120)
    assert StealMeter(str(tmp_path / "missing")).share() is None
