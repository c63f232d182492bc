"""Stage II, strand fitting: latent scalp texture, geometric, rendering and prior losses
(paper Sec. 3.4)."""

from __future__ import annotations

from pathlib import Path


def fit_strands(coarse_dir: Path, surface: Path, head_dir: Path, prior_dir: Path, out_dir: Path, profile: str, device: str) -> None:
    raise NotImplementedError("Stage II strand fitting is not built yet (no issue filed yet; see ARCHITECTURE.md)")
