"""The neural hair renderer: a rendering U-Net with gated convolutions (supplement, "Soft rendering";
the official code uses npbg++'s ``RefinerUNet(conv_block='gated', feature_scale=4)``, after
Rakhimov et al. 2022).

Input, per pixel: the soft-rasterised appearance descriptors (16 channels, the strands' appearance
texture values blended by :func:`hairlib.render.strands.render_strands`) concatenated with the
hard-rasterised projected orientations (4 channels, ``ORIENTATION_CHANNELS`` of
:mod:`hairlib.render.strands`). Output: RGB in [0, 1] (sigmoid), same size as the input.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class GatedConv2d(nn.Module):
    """Gated convolution (Yu et al. 2019): ELU(conv_f(x)) * sigmoid(conv_g(x)), one fused conv."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int = 3):
        super().__init__()
        self.conv = nn.Conv2d(in_channels, 2 * out_channels, kernel_size, padding=kernel_size // 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f, g = self.conv(x).chunk(2, dim=1)
        return F.elu(f) * torch.sigmoid(g)


class GatedBlock(nn.Sequential):
    """Two gated 3x3 convolutions."""

    def __init__(self, in_channels: int, out_channels: int):
        super().__init__(GatedConv2d(in_channels, out_channels), GatedConv2d(out_channels, out_channels))


class NeuralHairRenderer(nn.Module):
    """U-Net of gated blocks: ``levels`` resolutions, ``base * 2**i`` channels at level i,
    average-pool down, bilinear up with skip concatenation.

    Args:
        appearance_channels: soft-rasterised descriptor channels (16 in the paper).
        orientation_channels: hard-rasterised orientation channels (4).
        out_channels: 3 (RGB).
        base: channels at full resolution (16 = the official 64 / feature_scale 4).
        levels: resolutions (the official U-Net: 5); inputs are padded to a multiple of 2**(levels-1).
    """

    def __init__(self, appearance_channels: int = 16, orientation_channels: int = 4, out_channels: int = 3,
                 base: int = 16, levels: int = 4):
        super().__init__()
        if levels < 1 or base < 1:
            raise ValueError(f"NeuralHairRenderer: levels and base must be >= 1, got {levels}, {base}")
        self.in_channels = appearance_channels + orientation_channels
        self.levels = levels
        ch = [base * 2 ** i for i in range(levels)]
        self.down = nn.ModuleList([GatedBlock(self.in_channels if i == 0 else ch[i - 1], ch[i]) for i in range(levels)])
        self.up = nn.ModuleList([GatedBlock(ch[i + 1] + ch[i], ch[i]) for i in range(levels - 1)])
        self.head = nn.Conv2d(ch[0], out_channels, 1)

    def forward(self, appearance: torch.Tensor, orientation: torch.Tensor) -> torch.Tensor:
        """appearance (B, 16, H, W), orientation (B, 4, H, W) -> RGB (B, 3, H, W) in [0, 1]."""
        x = torch.cat([appearance, orientation], 1)
        if x.dim() != 4 or x.shape[1] != self.in_channels:
            raise ValueError(f"NeuralHairRenderer: expected (B, {self.in_channels}, H, W) inputs together, "
                             f"got {tuple(x.shape)}")
        H, W = x.shape[-2:]
        m = 2 ** (self.levels - 1)
        ph, pw = (-H) % m, (-W) % m
        if ph or pw:
            x = F.pad(x, (0, pw, 0, ph), mode="replicate")
        skips = []
        for i, block in enumerate(self.down):
            x = block(x if i == 0 else F.avg_pool2d(x, 2))
            skips.append(x)
        for i in reversed(range(self.levels - 1)):
            x = F.interpolate(x, size=skips[i].shape[-2:], mode="bilinear", align_corners=False)
            x = self.up[i](torch.cat([x, skips[i]], 1))
        return torch.sigmoid(self.head(x))[..., :H, :W]

    def render(self, appearance_hwc: torch.Tensor, orientation_hwc: torch.Tensor) -> torch.Tensor:
        """One view: appearance (H, W, 16) and orientation (H, W, 4) channels-last, as the
        rasterisers give them -> RGB (H, W, 3)."""
        a = appearance_hwc.permute(2, 0, 1)[None]
        o = orientation_hwc.permute(2, 0, 1)[None].to(a.dtype)
        return self.forward(a, o)[0].permute(1, 2, 0)
