"""The U-Net F of the hairstyle diffusion prior (an EDM / DDPM++-like architecture).

Input (B, C, H, W) latent textures (C = 64, H = W = 32 for Z_LR) and (B,) c_noise; output
the same shape. c_noise gets a sinusoidal positional embedding and an MLP; the embedding is
added (as a per-channel shift, plus a scale) inside every residual block. Residual blocks are
GroupNorm -> SiLU -> 3x3 conv (twice, dropout before the second), skip-scaled by 1/sqrt(2)
as in DDPM++; self-attention blocks at the resolutions in ``attn_resolutions``; average-pool
down-sampling and nearest up-sampling with skip connections by concatenation.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as Fn
from torch import nn


@dataclass
class UNetConfig:
    """Sizes of :class:`UNet` (all ints are channel counts except where noted)."""

    in_channels: int = 64
    resolution: int = 32  # input H = W, texels
    model_channels: int = 128
    channel_mult: tuple[int, ...] = (1, 2, 2)
    num_blocks: int = 4  # residual blocks per level (encoder); decoder has num_blocks + 1
    attn_resolutions: tuple[int, ...] = (16,)
    dropout: float = 0.1
    num_heads: int = 1

    def validate(self) -> None:
        where = "hairlib.prior.unet: UNetConfig"
        if self.resolution % (2 ** (len(self.channel_mult) - 1)):
            raise ValueError(f"{where}.resolution {self.resolution} not divisible by 2^(levels-1)")
        if min(self.in_channels, self.model_channels, self.num_blocks, self.num_heads) < 1 or not self.channel_mult:
            raise ValueError(f"{where}: channel counts, num_blocks, num_heads must be >= 1 and channel_mult non-empty")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"{where}.dropout {self.dropout} not in [0, 1)")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["channel_mult"], d["attn_resolutions"] = list(self.channel_mult), list(self.attn_resolutions)
        return d


def _groups(c: int) -> int:
    for g in (32, 16, 8, 4, 2):
        if c % g == 0 and c // g >= 2:
            return g
    return 1


class PositionalEmbedding(nn.Module):
    """Sinusoidal features of a scalar (B,) -> (B, num_channels)."""

    def __init__(self, num_channels: int, max_positions: int = 10000) -> None:
        super().__init__()
        half = num_channels // 2
        self.register_buffer("freqs", (1.0 / max_positions) ** (torch.arange(half, dtype=torch.float32) / half), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        arg = x.float()[:, None] * self.freqs[None, :]
        return torch.cat([arg.cos(), arg.sin()], dim=1)


class ResBlock(nn.Module):
    """Residual block conditioned on the noise embedding (scale and shift after the 2nd norm)."""

    def __init__(self, cin: int, cout: int, emb_ch: int, dropout: float, attention: bool, num_heads: int) -> None:
        super().__init__()
        self.norm0, self.conv0 = nn.GroupNorm(_groups(cin), cin), nn.Conv2d(cin, cout, 3, padding=1)
        self.affine = nn.Linear(emb_ch, 2 * cout)
        self.norm1, self.conv1 = nn.GroupNorm(_groups(cout), cout), nn.Conv2d(cout, cout, 3, padding=1)
        nn.init.zeros_(self.conv1.weight)
        nn.init.zeros_(self.conv1.bias)
        self.dropout = dropout
        self.skip = nn.Conv2d(cin, cout, 1) if cin != cout else nn.Identity()
        self.attn = SelfAttention(cout, num_heads) if attention else None

    def forward(self, x: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        h = self.conv0(Fn.silu(self.norm0(x)))
        scale, shift = self.affine(emb)[:, :, None, None].chunk(2, dim=1)
        h = Fn.silu(self.norm1(h) * (1 + scale) + shift)
        h = self.conv1(Fn.dropout(h, self.dropout, self.training))
        x = (h + self.skip(x)) / math.sqrt(2)
        return self.attn(x) if self.attn is not None else x


class SelfAttention(nn.Module):
    """Multi-head self-attention over the H x W texels, residual, skip-scaled by 1/sqrt(2)."""

    def __init__(self, ch: int, num_heads: int) -> None:
        super().__init__()
        if ch % num_heads:
            raise ValueError(f"hairlib.prior.unet: {ch} channels not divisible by {num_heads} heads")
        self.norm, self.qkv, self.proj = nn.GroupNorm(_groups(ch), ch), nn.Conv2d(ch, 3 * ch, 1), nn.Conv2d(ch, ch, 1)
        nn.init.zeros_(self.proj.weight)
        nn.init.zeros_(self.proj.bias)
        self.heads = num_heads

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h, w = x.shape
        q, k, v = self.qkv(self.norm(x)).reshape(b, 3, self.heads, c // self.heads, h * w).unbind(1)
        a = Fn.scaled_dot_product_attention(q.transpose(-1, -2), k.transpose(-1, -2), v.transpose(-1, -2))
        return (x + self.proj(a.transpose(-1, -2).reshape(b, c, h, w))) / math.sqrt(2)


class UNet(nn.Module):
    """F(x (B, C, H, W), c_noise (B,)) -> (B, C, H, W)."""

    def __init__(self, config: UNetConfig | None = None, **kw) -> None:
        super().__init__()
        cfg = config or UNetConfig(**kw)
        cfg.channel_mult, cfg.attn_resolutions = tuple(cfg.channel_mult), tuple(cfg.attn_resolutions)
        cfg.validate()
        self.config = cfg
        mc, emb_ch = cfg.model_channels, 4 * cfg.model_channels
        self.map_noise = PositionalEmbedding(mc)
        self.map = nn.Sequential(nn.Linear(mc, emb_ch), nn.SiLU(), nn.Linear(emb_ch, emb_ch), nn.SiLU())
        self.conv_in = nn.Conv2d(cfg.in_channels, mc, 3, padding=1)
        self.enc, skips, c, res = nn.ModuleList(), [mc], mc, cfg.resolution
        for level, mult in enumerate(cfg.channel_mult):
            if level > 0:
                self.enc.append(nn.AvgPool2d(2))
                res //= 2
                skips.append(c)
            for _ in range(cfg.num_blocks):
                self.enc.append(ResBlock(c, mc * mult, emb_ch, cfg.dropout, res in cfg.attn_resolutions, cfg.num_heads))
                c = mc * mult
                skips.append(c)
        self.mid = nn.ModuleList([ResBlock(c, c, emb_ch, cfg.dropout, True, cfg.num_heads),
                                  ResBlock(c, c, emb_ch, cfg.dropout, False, cfg.num_heads)])
        self.dec = nn.ModuleList()
        for level in reversed(range(len(cfg.channel_mult))):
            mult = cfg.channel_mult[level]
            for _ in range(cfg.num_blocks + 1):
                cs = skips.pop()
                self.dec.append(ResBlock(c + cs, mc * mult, emb_ch, cfg.dropout, res in cfg.attn_resolutions, cfg.num_heads))
                c = mc * mult
            if level > 0:
                self.dec.append(nn.Upsample(scale_factor=2, mode="nearest"))
                res *= 2
        self.norm_out, self.conv_out = nn.GroupNorm(_groups(c), c), nn.Conv2d(c, cfg.in_channels, 3, padding=1)
        nn.init.zeros_(self.conv_out.weight)
        nn.init.zeros_(self.conv_out.bias)

    def forward(self, x: torch.Tensor, c_noise: torch.Tensor) -> torch.Tensor:
        cfg = self.config
        if x.ndim != 4 or x.shape[1] != cfg.in_channels or x.shape[-1] % (2 ** (len(cfg.channel_mult) - 1)):
            raise ValueError(f"hairlib.prior.unet: input {tuple(x.shape)} does not fit {cfg.in_channels} channels "
                             f"and {len(cfg.channel_mult)} levels")
        emb = self.map(self.map_noise(c_noise.reshape(-1).expand(x.shape[0])))
        h = self.conv_in(x)
        hs = [h]
        for m in self.enc:
            h = m(h) if isinstance(m, nn.AvgPool2d) else m(h, emb)
            hs.append(h)
        for m in self.mid:
            h = m(h, emb)
        for m in self.dec:
            h = m(h) if isinstance(m, nn.Upsample) else m(torch.cat([h, hs.pop()], 1), emb)
        return self.conv_out(Fn.silu(self.norm_out(h)))

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())
