"""Torch device, CPU threads and numerics of a workflow job, from the config (never hard-coded).

Policy for every run whose numbers are reported (the workflow's jobs, the metric benchmarks):

* **device**: config key ``device`` through :func:`resolve_device`; ``auto`` is CUDA when torch
  sees one (the one with the most free memory when there are several, so that parallel GPU jobs
  under ``--resources gpu=N`` spread over the cards), else the CPU;
* **threads**: the rule's ``threads:`` (``snakemake.threads``) reach torch through
  :func:`configure_torch` (``torch.set_num_threads``) and numpy / scipy workers through the entry
  function's ``threads`` argument; nothing caps them behind the workflow's back;
* **matmul precision**: ``torch.set_float32_matmul_precision("highest")`` (full float32, no TF32
  on Ampere/Hopper), so a figure does not depend on the GPU generation it ran on; a speed-only
  benchmark may pass ``matmul_precision="high"`` and must say so in its report;
* **seeds**: each stage seeds its own generators from its config's ``seed`` (``torch.manual_seed``
  and ``numpy.random.default_rng(seed)`` inside the stage); :func:`configure_torch` with ``seed``
  also seeds Python's and numpy's global generators for code that draws from them. cuDNN
  autotuning stays off (``torch.backends.cudnn.benchmark = False``) so reruns pick the same
  kernels; bit-exact determinism on GPUs (``torch.use_deterministic_algorithms``) is not enforced.
"""

from __future__ import annotations

import re

MATMUL_PRECISION = "highest"
"""float32 matmul precision of reported runs (see the module docstring)."""


def resolve_device(spec="auto"):
    """Turn the config's ``device`` string (or a ``torch.device``) into a ``torch.device``.

    Args:
        spec: 'auto' (CUDA when available, the card with the most free memory; else CPU),
            'cpu', 'cuda', 'cuda:N' or 'mps'; a ``torch.device`` is returned as is.
    Raises:
        ValueError: for a malformed spec, or a device this machine does not have (the
            message names the config key ``device``).
    """
    import torch

    if isinstance(spec, torch.device):
        return spec
    if not re.fullmatch(r"auto|cpu|mps|cuda(:[0-9]+)?", spec or ""):
        raise ValueError(f"config key 'device': {spec!r} is not one of auto, cpu, cuda, cuda:N, mps")
    if spec == "auto":
        if not torch.cuda.is_available():
            return torch.device("cpu")
        n = torch.cuda.device_count()
        if n == 1:
            return torch.device("cuda:0")
        free = [torch.cuda.mem_get_info(i)[0] for i in range(n)]
        return torch.device(f"cuda:{max(range(n), key=lambda i: free[i])}")
    if spec.startswith("cuda"):
        if not torch.cuda.is_available():
            raise ValueError(f"config key 'device': {spec!r} requested but torch sees no CUDA device "
                             f"(torch {torch.__version__}); use 'cpu' or 'auto', or install a CUDA build via TORCH_SPEC")
        idx = int(spec.split(":")[1]) if ":" in spec else 0
        if idx >= torch.cuda.device_count():
            raise ValueError(f"config key 'device': {spec!r} but only {torch.cuda.device_count()} CUDA device(s)")
    if spec == "mps" and not (hasattr(torch.backends, "mps") and torch.backends.mps.is_available()):
        raise ValueError("config key 'device': 'mps' requested but not available")
    return torch.device(spec)


def configure_torch(device="auto", threads: int | None = None, *, seed: int | None = None,
                    matmul_precision: str = MATMUL_PRECISION):
    """Set up torch for one job and return its resolved ``torch.device``.

    Args:
        device: config key ``device`` or a ``torch.device`` (:func:`resolve_device`).
        threads: CPU threads of torch's intra-op pool (the rule's ``threads``); None leaves it.
        seed: also seed ``random``, ``numpy.random`` and ``torch`` globally (None: leave them).
        matmul_precision: ``torch.set_float32_matmul_precision`` ("highest" for reported runs).
    Raises:
        ValueError: a bad device (naming config key ``device``) or ``threads`` < 1.
    """
    import torch

    dev = resolve_device(device)
    if threads is not None:
        if int(threads) < 1:
            raise ValueError(f"threads must be >= 1, got {threads!r}")
        torch.set_num_threads(int(threads))
    torch.set_float32_matmul_precision(matmul_precision)
    torch.backends.cudnn.benchmark = False
    if seed is not None:
        import random

        import numpy as np

        random.seed(int(seed))
        np.random.seed(int(seed) % 2**32)
        torch.manual_seed(int(seed))
    return dev


def gpu_count() -> int:
    """CUDA devices torch sees (0 without CUDA): the ``gpu`` resource of the workflow profile."""
    try:
        import torch
    except ImportError:
        return 0
    return torch.cuda.device_count() if torch.cuda.is_available() else 0


def gpu_slots() -> int:
    """The workflow's ``gpu`` resource (``make run`` passes ``--resources gpu=<this>``): the CUDA
    devices torch sees, so that GPU jobs do not share a card; without CUDA, the CPU count, so that
    the resource does not serialise CPU jobs and each rule's ``threads`` alone decides how many run
    at once (two 1-thread Stage I or Stage II jobs side by side on a 2-core machine)."""
    import os

    n = gpu_count()
    return n if n > 0 else max(1, os.cpu_count() or 1)
