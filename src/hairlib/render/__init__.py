"""Differentiable hair rendering for Stage II (issue #16; supplement, "Soft rendering"), in torch
since PyTorch3D does not install here.

- :mod:`.quads`: camera-facing strand ribbons (``strand_quads``, ``strand_inside_edges``);
- :mod:`.binning`: K nearest faces per pixel without gradients, in bounded memory;
- :mod:`.raster`: ``soft_rasterize`` (PyTorch3D rasterise + ``softmax_rgb_blend``), ``hard_rasterize``;
- :mod:`.strands`: ``render_strands`` (soft), ``render_orientations`` (hard, 4 channels);
- :mod:`.neural`: ``NeuralHairRenderer``, the gated-convolution rendering U-Net.
"""

from __future__ import annotations

from hairlib.render.neural import NeuralHairRenderer
from hairlib.render.quads import strand_faces, strand_inside_edges, strand_quads
from hairlib.render.raster import RasterOutput, camera_for_size, hard_rasterize, occluder_depth_map, soft_rasterize
from hairlib.render.strands import (ORIENTATION_CHANNELS, OrientationRender, orientation_channels,
                                    projected_segment_angles, render_orientations, render_strands)

__all__ = ["NeuralHairRenderer", "ORIENTATION_CHANNELS", "OrientationRender", "RasterOutput", "camera_for_size",
           "hard_rasterize", "occluder_depth_map", "orientation_channels", "projected_segment_angles",
           "render_orientations", "render_strands", "soft_rasterize", "strand_faces", "strand_inside_edges",
           "strand_quads"]
