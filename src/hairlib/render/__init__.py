"""Differentiable hair rendering for Stage II: strand quads, soft rasteriser, neural hair
renderer (supplement, "Soft rendering"). Written in torch since PyTorch3D does not install here."""

from __future__ import annotations


def soft_rasterize(*args, **kwargs):
    raise NotImplementedError("the soft hair rasteriser is not built yet (no issue filed yet; see ARCHITECTURE.md)")
