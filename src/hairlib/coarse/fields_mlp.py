"""The ``mlp`` backend: the paper's networks (supplement, "Network architecture").

f_hair: positional encoding (8 harmonics), 8 hidden layers of 256, Softplus (beta 100), a skip
from the input to layer 4, geometric initialisation (a sphere of ``init_radius``), weight
normalisation as NeuS; outputs the SDF, a 256-d feature and beta (3, tanh). f_bust: the same
with 6 harmonics, SDF + feature. Colour: 4 layers of 256 on (x, PE(view), blended normal,
blended feature), sigmoid output. Gradients by autograd.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from .config import CoarseConfig
from .fields_base import CoarseFields, FieldOutput, positional_encoding


class SDFNetwork(nn.Module):
    """NeuS's SDF MLP with geometric initialisation; forward -> (N, 1 + d_out_extra)."""

    def __init__(self, harmonics: int, hidden: int, layers: int, skip: int, d_extra: int, radius: float) -> None:
        super().__init__()
        self.harmonics = harmonics
        d_in = 3 * (1 + 2 * harmonics)
        dims = [d_in] + [hidden] * layers + [1 + d_extra]
        self.skip = skip
        self.lins = nn.ModuleList()
        for i in range(len(dims) - 1):
            out_dim = dims[i + 1] - d_in if (i + 1) == skip else dims[i + 1]
            lin = nn.Linear(dims[i], out_dim)
            # geometric initialisation (Atzmon & Lipman, SAL), as NeuS's SDFNetwork
            if i == len(dims) - 2:
                nn.init.normal_(lin.weight, mean=math.sqrt(math.pi) / math.sqrt(dims[i]), std=1e-4)
                nn.init.constant_(lin.bias, -radius)
            elif i == 0 and harmonics > 0:
                nn.init.constant_(lin.bias, 0.0)
                nn.init.constant_(lin.weight[:, 3:], 0.0)
                nn.init.normal_(lin.weight[:, :3], 0.0, math.sqrt(2) / math.sqrt(out_dim))
            elif i == skip and harmonics > 0:
                nn.init.constant_(lin.bias, 0.0)
                nn.init.normal_(lin.weight, 0.0, math.sqrt(2) / math.sqrt(out_dim))
                nn.init.constant_(lin.weight[:, -(d_in - 3):], 0.0)
            else:
                nn.init.constant_(lin.bias, 0.0)
                nn.init.normal_(lin.weight, 0.0, math.sqrt(2) / math.sqrt(out_dim))
            self.lins.append(nn.utils.parametrizations.weight_norm(lin))
        self.act = nn.Softplus(beta=100)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        inp = positional_encoding(x, self.harmonics)
        h = inp
        for i, lin in enumerate(self.lins):
            if i == self.skip:
                h = torch.cat([h, inp], -1) / math.sqrt(2)
            h = lin(h)
            if i < len(self.lins) - 1:
                h = self.act(h)
        return h


class MLPFields(CoarseFields):
    """f_hair (SDF, feature, beta), f_bust (SDF, feature) and the colour MLP of the paper."""

    def __init__(self, cfg: CoarseConfig) -> None:
        super().__init__(cfg.init_inv_s)
        self.cfg = cfg
        F_ = cfg.mlp_feature
        self.hair = SDFNetwork(cfg.pe_hair, cfg.mlp_hidden, cfg.mlp_layers, cfg.mlp_skip, F_ + 3, cfg.init_radius)
        self.bust = SDFNetwork(cfg.pe_bust, cfg.mlp_hidden, cfg.mlp_layers, cfg.mlp_skip, F_, cfg.init_radius * 0.9)
        d_in = 3 + 3 * (1 + 2 * cfg.pe_view) + 3 + F_
        w = cfg.colour_mlp_hidden
        layers: list[nn.Module] = []
        for i in range(cfg.colour_mlp_layers):
            layers += [nn.utils.parametrizations.weight_norm(nn.Linear(d_in if i == 0 else w, w)), nn.ReLU()]
        layers.append(nn.utils.parametrizations.weight_norm(nn.Linear(w, 3)))
        self.colour_net = nn.Sequential(*layers)

    @staticmethod
    def _with_grad(net: nn.Module, x: torch.Tensor, create_graph: bool) -> tuple[torch.Tensor, torch.Tensor]:
        with torch.enable_grad():
            xg = x.detach().requires_grad_(True) if not x.requires_grad else x
            out = net(xg)
            g = torch.autograd.grad(out[:, 0].sum(), xg, create_graph=create_graph)[0]
        return out, g

    def forward(self, x: torch.Tensor, with_grad: bool = True) -> FieldOutput:
        create = with_grad and torch.is_grad_enabled()
        oh, gh = self._with_grad(self.hair, x, create)
        ob, gb = self._with_grad(self.bust, x, create)
        if not torch.is_grad_enabled():
            oh, ob = oh.detach(), ob.detach()
        F_ = self.cfg.mlp_feature
        return FieldOutput(oh[:, 0], ob[:, 0], gh, gb, oh[:, 1:1 + F_], ob[:, 1:], torch.tanh(oh[:, 1 + F_:]))

    def sdf(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.hair(x)[:, 0], self.bust(x)[:, 0]

    def bust_sdf_and_grad(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out, g = self._with_grad(self.bust, x, torch.is_grad_enabled())
        return out[:, 0], g

    def beta_at(self, x: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.hair(x)[:, 1 + self.cfg.mlp_feature:])

    def colour(self, x, view, normal, feature):
        inp = torch.cat([x, positional_encoding(view, self.cfg.pe_view), normal, feature], -1)
        return torch.sigmoid(self.colour_net(inp))


def build_fields(cfg: CoarseConfig, res: int | None = None) -> CoarseFields:
    """The backend's fields ('grid' or 'mlp'); ``res``: the grid resolution to build at."""
    if cfg.backend == "grid":
        from .fields_grid import GridFields

        return GridFields(cfg, res)
    if cfg.backend == "mlp":
        return MLPFields(cfg)
    raise ValueError(f"config key 'coarse.backend': {cfg.backend!r} trains no fields (choose grid or mlp)")
