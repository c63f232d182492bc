"""Shared training utilities for the hair priors (strand VAE and diffusion prior).

* :class:`CheckpointManager`: periodic, atomic (temp file + rename) ``ckpt_step{N}.pt``
  files holding model, optimizer, scheduler, optional EMA, every RNG state (torch, CUDA,
  numpy's global, Python's ``random`` and any named ``torch.Generator`` /
  ``numpy.random.Generator`` the loop uses), the step and the resolved config;
  :meth:`CheckpointManager.resume` restores all of it so that a killed run ends exactly
  where an uninterrupted one would.
* :class:`LossGuard`: raises :class:`TrainingDiverged` on a NaN/inf loss term or a total
  loss above ``explode_factor`` x its running median; the message names the step, every
  loss term and the last good checkpoint.
* :class:`CurveLogger`: appends step, loss terms, learning rate and elapsed time to a CSV
  and re-plots a PNG (matplotlib, Agg backend).
* :class:`EMA`: exponential moving average of a model's parameters and buffers.
* :class:`StealMeter`: the share of the machine's CPU time its hypervisor gave to other guests
  ("steal" in ``/proc/stat``) over a run, logged beside training times on shared machines.
"""

from __future__ import annotations

import csv
import hashlib
import math
import os
import random
import re
import time
from collections import deque
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

_CKPT_RE = re.compile(r"^ckpt_step(\d+)\.pt$")


class TrainingDiverged(RuntimeError):
    """A loss became NaN/inf or exploded; the message names step, loss terms and checkpoint."""


def file_sha256(path: str | Path, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file (used to tie a trained model to its dataset)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(chunk), b""):
            h.update(block)
    return h.hexdigest()


def atomic_torch_save(obj: Any, path: str | Path) -> Path:
    """``torch.save`` to ``path`` via a temporary file in the same folder and ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        torch.save(obj, tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


# ------------------------------------------------------------------ RNG state
def _rng_state(generators: Mapping[str, Any] | None) -> dict[str, Any]:
    state: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "numpy": np.random.get_state(),
        "python": random.getstate(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
        "generators": {},
    }
    for name, gen in (generators or {}).items():
        if isinstance(gen, torch.Generator):
            state["generators"][name] = ("torch", gen.get_state())
        elif isinstance(gen, np.random.Generator):
            state["generators"][name] = ("numpy", gen.bit_generator.state)
        else:
            raise ValueError(f"prior/training.py: generator {name!r} is a {type(gen).__name__}, "
                             "expected torch.Generator or numpy.random.Generator")
    return state


def _restore_rng(state: Mapping[str, Any], generators: Mapping[str, Any] | None, path: Path) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
    if state.get("cuda") is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    saved = state.get("generators", {})
    for name, gen in (generators or {}).items():
        if name not in saved:
            raise ValueError(f"{path}: checkpoint has no state for generator {name!r} (has {sorted(saved)})")
        kind, st = saved[name]
        if isinstance(gen, torch.Generator) and kind == "torch":
            gen.set_state(st)
        elif isinstance(gen, np.random.Generator) and kind == "numpy":
            gen.bit_generator.state = st
        else:
            raise ValueError(f"{path}: generator {name!r} saved as {kind}, given a {type(gen).__name__}")


# --------------------------------------------------------------- CPU steal
def _proc_stat_cpu(path: str = "/proc/stat") -> tuple[int, int] | None:
    """(steal, total) jiffies summed over CPUs from the first line of ``/proc/stat``; None where absent."""
    try:
        with open(path) as fh:
            fields = fh.readline().split()
    except OSError:
        return None
    if len(fields) < 9 or fields[0] != "cpu":
        return None
    vals = [int(v) for v in fields[1:9]]  # user nice system idle iowait irq softirq steal
    return vals[7], sum(vals)


class StealMeter:
    """Share of all CPU time that was stolen (hypervisor gave it to other guests) since construction.

    ``share()`` is steal / (user + nice + system + idle + iowait + irq + softirq + steal) over the
    interval, in [0, 1], or None where ``/proc/stat`` is unavailable (not Linux).
    """

    def __init__(self, path: str = "/proc/stat") -> None:
        self.path = path
        self.start = _proc_stat_cpu(path)

    def share(self) -> float | None:
        now = _proc_stat_cpu(self.path)
        if now is None or self.start is None or now[1] <= self.start[1]:
            return None
        return (now[0] - self.start[0]) / (now[1] - self.start[1])


# ------------------------------------------------------------- checkpointing
class CheckpointManager:
    """Periodic atomic checkpoints ``<directory>/ckpt_step{N}.pt``, keeping the newest ``keep``.

    Args:
        directory: checkpoint folder (created on first save).
        every_steps: :meth:`due` is true when ``step % every_steps == 0`` (step >= 1).
        keep: how many of the newest checkpoints to keep (>= 1).
    """

    def __init__(self, directory: str | Path, every_steps: int, keep: int = 3) -> None:
        if int(every_steps) < 1:
            raise ValueError(f"prior/training.py: CheckpointManager every_steps must be >= 1, got {every_steps}")
        if int(keep) < 1:
            raise ValueError(f"prior/training.py: CheckpointManager keep must be >= 1, got {keep}")
        self.directory = Path(directory)
        self.every_steps = int(every_steps)
        self.keep = int(keep)
        self.last_path: Path | None = self.latest()

    def due(self, step: int) -> bool:
        """Whether a checkpoint is due after optimisation step ``step`` (1-based count of steps done)."""
        return step >= 1 and step % self.every_steps == 0

    def checkpoints(self) -> list[tuple[int, Path]]:
        """(step, path) of every checkpoint in the folder, oldest first."""
        if not self.directory.is_dir():
            return []
        found = [(int(m.group(1)), p) for p in self.directory.iterdir() if (m := _CKPT_RE.match(p.name))]
        return sorted(found)

    def latest(self) -> Path | None:
        """Path of the newest checkpoint, or None."""
        cks = self.checkpoints()
        return cks[-1][1] if cks else None

    def clear(self) -> int:
        """Delete every checkpoint of the folder (a fresh, non-resumed run); returns how many."""
        cks = self.checkpoints()
        for _, p in cks:
            p.unlink(missing_ok=True)
        self.last_path = None
        return len(cks)

    def save(self, step: int, *, model: torch.nn.Module, optimizer: torch.optim.Optimizer,
             scheduler: Any | None = None, ema: Any | None = None, config: Mapping[str, Any] | None = None,
             generators: Mapping[str, Any] | None = None, extra: Mapping[str, Any] | None = None) -> Path:
        """Write ``ckpt_step{step}.pt`` atomically and prune old ones; returns its path.

        ``step`` is the number of optimisation steps done; ``extra`` is any picklable state
        of the loop (e.g. the LossGuard's history); ``generators`` are named RNG objects.
        """
        state = {
            "step": int(step),
            "model": model.state_dict(),
            "optimizer": optimizer.state_dict(),
            "scheduler": scheduler.state_dict() if scheduler is not None else None,
            "ema": ema.state_dict() if ema is not None else None,
            "rng": _rng_state(generators),
            "config": dict(config or {}),
            "extra": dict(extra or {}),
            "saved_at": time.time(),
        }
        path = atomic_torch_save(state, self.directory / f"ckpt_step{int(step)}.pt")
        self.last_path = path
        for _, old in self.checkpoints()[: -self.keep]:
            old.unlink(missing_ok=True)
        return path

    def resume(self, *, model: torch.nn.Module, optimizer: torch.optim.Optimizer, scheduler: Any | None = None,
               ema: Any | None = None, generators: Mapping[str, Any] | None = None,
               map_location: str | torch.device = "cpu", path: str | Path | None = None) -> dict[str, Any] | None:
        """Restore the newest checkpoint (or ``path``) into the given objects.

        Returns:
            None when there is no checkpoint, else a dict with ``step``, ``config``,
            ``extra`` and ``path``. Raises ValueError naming the file when it lacks a part
            that was asked for (e.g. an EMA) or does not load.
        """
        path = Path(path) if path is not None else self.latest()
        if path is None:
            return None
        try:
            state = torch.load(path, map_location=map_location, weights_only=False)
        except Exception as exc:  # noqa: BLE001 - re-raised with the file name
            raise ValueError(f"{path}: cannot load checkpoint ({type(exc).__name__}: {exc})") from exc
        for key in ("step", "model", "optimizer", "rng"):
            if key not in state:
                raise ValueError(f"{path}: checkpoint lacks key {key!r}")
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        for name, obj in (("scheduler", scheduler), ("ema", ema)):
            if obj is None:
                continue
            if state.get(name) is None:
                raise ValueError(f"{path}: checkpoint has no {name} state but one was given to resume")
            obj.load_state_dict(state[name])
        _restore_rng(state["rng"], generators, path)
        self.last_path = path
        return {"step": int(state["step"]), "config": state.get("config", {}),
                "extra": state.get("extra", {}), "path": path}


# ------------------------------------------------------------------------ EMA
class EMA:
    """Exponential moving average of a model's floating-point parameters and buffers.

    ``update()`` after each optimiser step: shadow = decay * shadow + (1 - decay) * param.
    """

    def __init__(self, model: torch.nn.Module, decay: float = 0.999) -> None:
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"prior/training.py: EMA decay must be in [0, 1), got {decay}")
        self.decay = float(decay)
        self.model = model
        self.shadow = {k: v.detach().clone() for k, v in model.state_dict().items()}

    @torch.no_grad()
    def update(self, decay: float | None = None) -> None:
        d = self.decay if decay is None else float(decay)
        for k, v in self.model.state_dict().items():
            if v.dtype.is_floating_point:
                self.shadow[k].mul_(d).add_(v.detach(), alpha=1.0 - d)
            else:
                self.shadow[k].copy_(v)

    def copy_to(self, model: torch.nn.Module) -> None:
        """Load the averaged weights into ``model``."""
        model.load_state_dict(self.shadow)

    def state_dict(self) -> dict[str, Any]:
        return {"decay": self.decay, "shadow": {k: v.clone() for k, v in self.shadow.items()}}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.decay = float(state["decay"])
        self.shadow = {k: v.clone() for k, v in state["shadow"].items()}


# ------------------------------------------------------------------ loss guard
class LossGuard:
    """Stop training on a NaN/inf loss term or an exploding total loss.

    Args:
        explode_factor: the monitored loss exploding means > factor x running median.
        window: number of recent good values in the running median.
        warmup: no explosion check before this many good values were seen.
        monitor: key of the loss dict to test for explosion (default: "total").
        checkpoints: the run's CheckpointManager (its last path is named in the message).
        every: :meth:`observe` keeps the loss terms on their device and checks them every
            ``every`` steps with one transfer (no per-step ``.item()`` sync on a GPU); the
            message still names the first bad step. Call :meth:`flush` before saving a
            checkpoint, so that no checkpoint holds weights of an unchecked step.
    """

    def __init__(self, explode_factor: float = 20.0, window: int = 100, warmup: int = 20, monitor: str = "total",
                 checkpoints: CheckpointManager | None = None, every: int = 1) -> None:
        if explode_factor <= 1.0:
            raise ValueError(f"prior/training.py: LossGuard explode_factor must be > 1, got {explode_factor}")
        self.explode_factor = float(explode_factor)
        self.window = int(window)
        self.warmup = int(warmup)
        self.monitor = monitor
        self.checkpoints = checkpoints
        self.history: deque[float] = deque(maxlen=self.window)
        if int(every) < 1:
            raise ValueError(f"prior/training.py: LossGuard every must be >= 1, got {every}")
        self.every = int(every)
        self._pending: list[tuple[int, tuple[str, ...], torch.Tensor]] = []

    def _fail(self, step: int, losses: Mapping[str, float], why: str) -> None:
        terms = ", ".join(f"{k}={v:.6g}" for k, v in losses.items())
        last = self.checkpoints.last_path if self.checkpoints is not None else None
        raise TrainingDiverged(f"training diverged at step {step}: {why}; loss terms: {terms}; "
                               f"last good checkpoint: {last if last is not None else 'none'}")

    def check(self, step: int, losses: Mapping[str, float | torch.Tensor]) -> None:
        """Raise TrainingDiverged if any term is non-finite or the monitored one exploded."""
        vals = {k: float(v.detach().item() if torch.is_tensor(v) else v) for k, v in losses.items()}
        bad = [k for k, v in vals.items() if not math.isfinite(v)]
        if bad:
            self._fail(step, vals, f"non-finite loss term(s) {', '.join(bad)}")
        value = vals.get(self.monitor, next(iter(vals.values()), 0.0))
        if len(self.history) >= self.warmup:
            med = float(np.median(self.history))
            if med > 0 and value > self.explode_factor * med:
                self._fail(step, vals, f"{self.monitor}={value:.6g} exceeds {self.explode_factor:g} x running "
                                       f"median {med:.6g}")
        self.history.append(value)

    def observe(self, step: int, losses: Mapping[str, torch.Tensor]) -> None:
        """Queue one step's loss terms (0-d tensors) without a device sync; every ``every`` steps
        :meth:`flush` checks the queued steps in order (TrainingDiverged naming the first bad one)."""
        keys = tuple(losses)
        row = torch.stack([(v.detach() if torch.is_tensor(v) else torch.tensor(float(v))).float().reshape(())
                           for v in losses.values()])
        self._pending.append((int(step), keys, row))
        if len(self._pending) >= self.every:
            self.flush()

    def flush(self) -> None:
        """Check every queued step (one device-to-host copy for all of them)."""
        if not self._pending:
            return
        pending, self._pending = self._pending, []
        rows = torch.stack([r.to(pending[0][2].device) for _, _, r in pending]).cpu().tolist()
        for (step, keys, _), vals in zip(pending, rows):
            self.check(step, dict(zip(keys, vals)))

    def state_dict(self) -> dict[str, Any]:
        self.flush()
        return {"history": list(self.history)}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.history = deque(state.get("history", []), maxlen=self.window)


# --------------------------------------------------------------------- curves
class CurveLogger:
    """Training curves: a CSV (step, loss terms, lr, time_s) and a PNG re-plotted on demand.

    Args:
        csv_path, png_path: output files (folders created).
        resume_step: None starts a fresh CSV; an int keeps the existing rows with
            step <= resume_step (a resumed run continues the same file) and the
            elapsed time continues from the last kept row.
    """

    def __init__(self, csv_path: str | Path, png_path: str | Path, resume_step: int | None = None) -> None:
        self.csv_path, self.png_path = Path(csv_path), Path(png_path)
        self.csv_path.parent.mkdir(parents=True, exist_ok=True)
        self.png_path.parent.mkdir(parents=True, exist_ok=True)
        self.columns: list[str] | None = None
        self._time0 = 0.0
        rows: list[dict[str, str]] = []
        if resume_step is not None and self.csv_path.is_file():
            with open(self.csv_path, newline="") as fh:
                reader = csv.DictReader(fh)
                self.columns = list(reader.fieldnames or []) or None
                rows = [r for r in reader if int(float(r["step"])) <= resume_step]
            if rows:
                self._time0 = float(rows[-1].get("time_s") or 0.0)
        if self.columns is not None:
            self._rewrite(rows)
        elif self.csv_path.exists():
            self.csv_path.unlink()
        self._start = time.perf_counter()

    def _rewrite(self, rows: list[dict[str, str]]) -> None:
        tmp = self.csv_path.with_name(f".{self.csv_path.name}.tmp")
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=self.columns)
            w.writeheader()
            w.writerows(rows)
        os.replace(tmp, self.csv_path)

    def log(self, step: int, losses: Mapping[str, float | torch.Tensor], lr: float) -> None:
        """Append one row; the columns are fixed by the first row (new keys raise ValueError)."""
        row: dict[str, Any] = {"step": int(step)}
        for k, v in losses.items():
            row[k] = float(v.detach().item() if torch.is_tensor(v) else v)
        row["lr"] = float(lr)
        row["time_s"] = round(self._time0 + time.perf_counter() - self._start, 4)
        if self.columns is None:
            self.columns = list(row)
            self._rewrite([])
        extra = set(row) - set(self.columns)
        if extra:
            raise ValueError(f"{self.csv_path}: loss keys {sorted(extra)} not among the CSV columns {self.columns}")
        with open(self.csv_path, "a", newline="") as fh:
            csv.DictWriter(fh, fieldnames=self.columns).writerow(row)

    def read(self) -> dict[str, np.ndarray]:
        """The CSV as column name -> float array (empty dict before the first row)."""
        if not self.csv_path.is_file():
            return {}
        with open(self.csv_path, newline="") as fh:
            rows = list(csv.DictReader(fh))
        if not rows:
            return {}
        return {k: np.array([float(r[k]) if r[k] not in ("", None) else np.nan for r in rows]) for k in rows[0]}

    def plot(self) -> Path:
        """Re-plot every loss column (log y) and the learning rate against step; returns the PNG path."""
        import matplotlib

        matplotlib.use("Agg", force=True)
        import matplotlib.pyplot as plt

        data = self.read()
        fig, (ax, ax_lr) = plt.subplots(1, 2, figsize=(10, 3.6))
        if data:
            for k, v in data.items():
                if k in ("step", "lr", "time_s"):
                    continue
                pos = np.where(v > 0, v, np.nan)
                ax.plot(data["step"], pos, label=k, lw=1)
            ax_lr.plot(data["step"], data["lr"], color="k", lw=1)
            if np.any(np.isfinite(data["lr"]) & (data["lr"] > 0)):
                ax_lr.set_yscale("log")
            if any(np.any(np.isfinite(v) & (v > 0)) for k, v in data.items() if k not in ("step", "lr", "time_s")):
                ax.set_yscale("log")
            ax.legend(fontsize=7)
        ax.set_xlabel("step")
        ax.set_ylabel("loss")
        ax_lr.set_xlabel("step")
        ax_lr.set_ylabel("learning rate")
        fig.suptitle(self.csv_path.stem)
        fig.tight_layout()
        tmp = self.png_path.with_name(f".{self.png_path.stem}.tmp.png")
        fig.savefig(tmp, dpi=90)
        plt.close(fig)
        os.replace(tmp, self.png_path)
        return self.png_path
