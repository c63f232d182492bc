"""Helpers every rule's entry function shares: logging to the job's log, atomic outputs, run folders."""

from __future__ import annotations

import contextlib
import logging
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Iterator, Sequence

log = logging.getLogger("hairlib")

class _Tee:
    """A text stream writing to several streams (stderr and the job's log file)."""

    def __init__(self, *streams) -> None:
        self.streams = streams

    def write(self, text: str) -> int:
        for s in self.streams:
            s.write(text)
            s.flush()
        return len(text)

    def flush(self) -> None:
        for s in self.streams:
            s.flush()

    def isatty(self) -> bool:
        return False


def setup_logging(log_path: str | Path | None = None, level: int = logging.INFO) -> None:
    """Send logging and everything written to stderr (tracebacks included) to stderr and,
    when given, to ``log_path`` (Snakemake's ``log:`` file)."""
    if log_path:
        Path(log_path).parent.mkdir(parents=True, exist_ok=True)
        log_file = open(log_path, "w", buffering=1)  # noqa: SIM115 - lives as long as the job
        sys.stderr = _Tee(sys.__stderr__, log_file)
        sys.stdout = _Tee(sys.__stdout__, log_file)
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s",
                        handlers=[logging.StreamHandler(sys.stderr)], force=True)
    job = getattr(sys.modules.get("__main__"), "snakemake", None)  # set in a rule's script by Snakemake
    if job is not None:
        log_job_start(job)


def log_job_start(job) -> None:
    """First lines of a rule's log: rule, wildcards, threads, resources and the resolved params
    (the stage configs the rule passes its entry function); its timings are logged at exit."""
    import atexit
    import json
    import resource
    import time

    def plain(v):
        return {k: plain(x) for k, x in v.items()} if isinstance(v, dict) else (
            [plain(x) for x in v] if isinstance(v, (list, tuple)) else v)

    params = {k: plain(v) for k, v in dict(job.params.items()).items() if k != "code"}
    wildcards = dict(job.wildcards.items())
    log.info("job %s %s threads=%s resources=%s", job.rule, wildcards, job.threads,
             {k: v for k, v in dict(job.resources.items()).items() if k not in ("_cores", "_nodes", "tmpdir")})
    log.info("resolved config: %s", json.dumps(params, sort_keys=True, default=str))
    t0, c0 = time.perf_counter(), time.process_time()

    def timings() -> None:
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        ch = resource.getrusage(resource.RUSAGE_CHILDREN)
        log.info("timings of %s: %.2f s wall, %.2f s CPU (+%.2f s in subprocesses), peak memory %.0f MB",
                 job.rule, time.perf_counter() - t0, time.process_time() - c0, ch.ru_utime + ch.ru_stime, rss)

    atexit.register(timings)


@contextlib.contextmanager
def atomic_output_dir(out_dir: str | Path) -> Iterator[Path]:
    """Yield a temporary sibling of ``out_dir`` that replaces ``out_dir`` only when the block
    completes, so a failed or killed job never leaves a half-written folder (or loses the old one
    before a new one is complete)."""
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.tmp-", dir=out_dir.parent))
    try:
        yield tmp
        if out_dir.exists():
            shutil.rmtree(out_dir)
        tmp.rename(out_dir)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def atomic_file(out: str | Path) -> Path:
    """The temporary sibling ``<stem>.tmp<suffix>`` of ``out`` (its folder created): write there,
    then ``tmp.replace(out)``, so a killed job never leaves a half-written ``out``."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    return out.with_name(out.stem + ".tmp" + out.suffix)


def publish_file(src: str | Path, out: str | Path) -> Path:
    """Copy ``src`` to ``out`` atomically (through :func:`atomic_file`)."""
    tmp = atomic_file(out)
    shutil.copy2(src, tmp)
    tmp.replace(out)
    return Path(out)


def resolve_config(value, cls, key: str):
    """``value`` as a ``cls`` config: returned as is, or rebuilt from the plain dict the workflow
    passes as a param (:func:`hairlib.stage_config.config_dict`); ValueError naming ``key``."""
    from ..stage_config import override

    if isinstance(value, cls):
        return value
    if not isinstance(value, dict):
        raise ValueError(f"config key '{key}': expected a {cls.__name__} or a mapping, got {type(value).__name__}")
    data = {k: v for k, v in value.items() if k != "__config__"}
    return override(cls(), data, key)


def training_run_dir(out_pt: Path, name: str, cfg, inputs: Sequence[str | Path],
                     code: Sequence[str] = ("hairlib.prior",)) -> Path:
    """``<out_pt's folder>/runs/<name>-<key>/``: checkpoints, curves, reports and samples of one training run.

    The key hashes the resolved config (:func:`hairlib.stage_config.config_hash`: sizes, seed and
    every other field), the import closure of the ``code`` modules and the input files, so a
    rerun after an interruption resumes from its checkpoints, while a changed setting, input or
    code starts a fresh run instead of resuming an incompatible one.
    """
    import hashlib

    from ..prior.training import file_sha256
    from ..provenance import package_hash
    from ..stage_config import config_hash

    h = hashlib.sha256(f"{config_hash(cfg)}|{package_hash(*code)}".encode())
    for p in inputs:
        h.update(file_sha256(p).encode())
    return Path(out_pt).parent / "runs" / f"{name}-{h.hexdigest()[:12]}"
