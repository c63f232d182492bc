"""Torch device selection from the config key ``device`` (never hard-coded)."""

from __future__ import annotations

import re


def resolve_device(spec: str = "auto"):
    """Turn the config's ``device`` string into a ``torch.device``.

    Args:
        spec: 'auto' (CUDA when available, else CPU), 'cpu', 'cuda', 'cuda:N' or 'mps'.
    Raises:
        ValueError: for a malformed spec, or a device this machine does not have (the
            message names the config key ``device``).
    """
    import torch

    if not re.fullmatch(r"auto|cpu|mps|cuda(:[0-9]+)?", spec or ""):
        raise ValueError(f"config key 'device': {spec!r} is not one of auto, cpu, cuda, cuda:N, mps")
    if spec == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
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
