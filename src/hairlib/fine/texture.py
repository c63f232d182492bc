"""Latent scalp textures Z_geom (64 ch) and Z_app (16 ch), parameterised by one U-Net (deep image prior).

Supplement, "Texture parametrization": both textures are predicted by one U-Net from a constant grid
of UV coordinates passed through a positional encoding of 6 sine and cosine frequencies. The output
is an R x R texture over scalp UV with the convention of :mod:`hairlib.prior.textures`: texel (i, j)
sits at (u, v) = ((j + 0.5) / R, (i + 0.5) / R), so ``grid_sample`` with x = 2u - 1, y = 2v - 1 and
``align_corners=False`` reads it at any UV.

On a CPU the U-Net may run on a coarser S x S grid whose output is bilinearly up-sampled to R
(``unet_input_resolution``); with S = R it is the paper's network size.
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F


def positional_encoding(uv: torch.Tensor, num_frequencies: int) -> torch.Tensor:
    """(2, H, W) coordinates in [-1, 1] -> (2 + 4F, H, W): the coordinates, then sin and cos of
    2^k pi x for k = 0..F-1 (NeRF's encoding)."""
    out = [uv]
    for k in range(num_frequencies):
        out += [torch.sin((2.0 ** k) * math.pi * uv), torch.cos((2.0 ** k) * math.pi * uv)]
    return torch.cat(out, 0)


def uv_grid(resolution: int, device=None) -> torch.Tensor:
    """(2, S, S) texel-centre coordinates in [-1, 1]: channel 0 = 2u - 1 (columns), 1 = 2v - 1 (rows)."""
    c = (torch.arange(resolution, dtype=torch.float32, device=device) + 0.5) / resolution * 2 - 1
    vv, uu = torch.meshgrid(c, c, indexing="ij")
    return torch.stack([uu, vv], 0)


class _Block(nn.Module):
    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1), nn.LeakyReLU(0.2),
                                 nn.Conv2d(cout, cout, 3, padding=1), nn.LeakyReLU(0.2))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class TextureUNet(nn.Module):
    """U-Net from the encoded UV grid to C_geom + C_app channels (deep image prior).

    Args:
        out_channels: 64 + 16 in the paper.
        width: channels of the first level (doubled per level, capped at 8 x width).
        levels: down-sampling steps (max-pool 2), bilinear up-sampling with skip connections.
        input_resolution: S, the grid the network runs on; ``resolution`` R >= S the output size.
        pe_frequencies: F of :func:`positional_encoding`.
    """

    def __init__(self, out_channels: int, width: int = 16, levels: int = 3, input_resolution: int = 64,
                 resolution: int = 256, pe_frequencies: int = 6) -> None:
        super().__init__()
        if resolution % input_resolution or input_resolution % (2 ** levels):
            raise ValueError(f"fine/texture.py: input_resolution {input_resolution} must divide {resolution} "
                             f"and be divisible by 2^{levels}")
        self.resolution, self.input_resolution = int(resolution), int(input_resolution)
        self.register_buffer("encoder_input", positional_encoding(uv_grid(input_resolution), pe_frequencies)[None])
        cin = self.encoder_input.shape[1]
        widths = [min(width * 2 ** k, 8 * width) for k in range(levels + 1)]
        self.down = nn.ModuleList()
        c = cin
        for w in widths:
            self.down.append(_Block(c, w))
            c = w
        self.up = nn.ModuleList(_Block(widths[k + 1] + widths[k], widths[k]) for k in reversed(range(levels)))
        self.head = nn.Conv2d(widths[0], out_channels, 1)
        nn.init.normal_(self.head.weight, std=1e-3)
        nn.init.zeros_(self.head.bias)

    def forward(self) -> torch.Tensor:
        """(C, R, R) texture."""
        x = self.encoder_input
        skips = []
        for k, block in enumerate(self.down):
            x = block(x if k == 0 else F.max_pool2d(x, 2))
            skips.append(x)
        for block, skip in zip(self.up, reversed(skips[:-1])):
            x = block(torch.cat([F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False), skip], 1))
        out = self.head(x)
        if self.resolution != self.input_resolution:
            out = F.interpolate(out, size=(self.resolution, self.resolution), mode="bilinear", align_corners=False)
        return out[0]


def sample_texture(texture: torch.Tensor, uv: torch.Tensor) -> torch.Tensor:
    """Bilinear lookup of a (C, R, R) texture at (N, 2) UV in [0, 1] -> (N, C) (differentiable in both)."""
    g = (uv * 2 - 1).to(texture.dtype).reshape(1, 1, -1, 2)
    return F.grid_sample(texture[None], g, mode="bilinear", padding_mode="border", align_corners=False)[0, :, 0].T
