"""The ``grid`` backend: dense voxel grids in plain torch (DVGO / Voxurf style) for the CPU.

f_hair and f_bust are (N, N, N) grids over the unit cube [-1, 1]^3 (unit frame), sampled
trilinearly with ``grid_sample``; their normals come from central finite differences of the
grid computed once per step (:meth:`GridFields.prepare`) and interpolated like the SDF (one
4-channel lookup per field). Features and beta live in coarser grids; a small MLP gives the
colour. Resolution grows coarse to fine (:meth:`GridFields.set_resolution`).

Volumes are stored (C, Nx, Ny, Nz), axis i along x as in :mod:`hairlib.coarse.grids`.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .config import CoarseConfig
from .fields_base import CoarseFields, FieldOutput, positional_encoding


def _lookup(volume: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """volume (C, Nx, Ny, Nz) over [-1, 1]^3 at unit-frame points x (N, 3) -> (N, C), trilinear."""
    g = x.flip(-1).reshape(1, -1, 1, 1, 3)  # grid_sample's last coordinate indexes the last axis (z)
    out = F.grid_sample(volume[None], g, mode="bilinear", padding_mode="border", align_corners=True)
    return out[0, :, :, 0, 0].T


def _central_gradient(sdf: torch.Tensor) -> torch.Tensor:
    """(Nx, Ny, Nz) grid over [-1, 1]^3 -> (3, Nx, Ny, Nz) central differences (one-sided at borders)."""
    h = 2.0 / (sdf.shape[0] - 1)
    grads = []
    for axis in range(3):
        g = torch.gradient(sdf, spacing=h, dim=axis)[0]
        grads.append(g)
    return torch.stack(grads, 0)


def sphere_grid(res: int, radius: float, device=None) -> torch.Tensor:
    """(res, res, res) SDF of a sphere of ``radius`` at the origin over [-1, 1]^3."""
    a = torch.linspace(-1, 1, res, device=device)
    X = torch.stack(torch.meshgrid(a, a, a, indexing="ij"), -1)
    return X.norm(dim=-1) - radius


class GridFields(CoarseFields):
    """Dense-grid f_hair, f_bust, features and beta plus a small colour MLP."""

    def __init__(self, cfg: CoarseConfig, res: int | None = None) -> None:
        super().__init__(cfg.init_inv_s)
        res = int(res or cfg.grid_res[0])
        self.cfg = cfg
        self.sdf_hair = nn.Parameter(sphere_grid(res, cfg.init_radius))
        self.sdf_bust = nn.Parameter(sphere_grid(res, cfg.init_radius * 0.9))
        m, f = cfg.feature_res, cfg.feature_dim
        self.feat_hair = nn.Parameter(torch.zeros(f + 3, m, m, m))  # feature + beta
        self.feat_bust = nn.Parameter(torch.zeros(f, m, m, m))
        with torch.no_grad():
            self.feat_hair[f:].normal_(0, 0.1)
        d_in = 3 + 3 + 3 * 2 * cfg.pe_view + 3 + f
        layers: list[nn.Module] = []
        w = cfg.colour_hidden
        for i in range(cfg.colour_layers):
            layers += [nn.Linear(d_in if i == 0 else w, w), nn.ReLU()]
        layers.append(nn.Linear(w if cfg.colour_layers else d_in, 3))
        self.colour_net = nn.Sequential(*layers)
        self._vol: torch.Tensor | None = None
        self._sdf2: torch.Tensor | None = None
        self._feat: torch.Tensor | None = None

    @property
    def resolution(self) -> int:
        return int(self.sdf_hair.shape[0])

    @torch.no_grad()
    def init_bust(self, sdf: torch.Tensor) -> None:
        """Start f_bust from ``sdf`` (N, N, N) over [-1, 1]^3, unit frame (e.g. :attr:`CoarseData.head_sdf`),
        resampled trilinearly to the current resolution."""
        if sdf.dim() != 3:
            raise ValueError(f"GridFields.init_bust: expected an (N, N, N) grid, got {tuple(sdf.shape)}")
        r = self.resolution
        new = sdf.to(self.sdf_bust) if tuple(sdf.shape) == (r, r, r) else F.interpolate(
            sdf.to(self.sdf_bust)[None, None], size=(r, r, r), mode="trilinear", align_corners=True)[0, 0]
        self.sdf_bust.copy_(new)
        self._vol = self._sdf2 = self._feat = None

    @torch.no_grad()
    def set_resolution(self, res: int) -> bool:
        """Resample both SDF grids to ``res``^3 (trilinear); returns whether anything changed
        (then the optimiser must be rebuilt: the parameters are new tensors)."""
        if res == self.resolution:
            return False
        for name in ("sdf_hair", "sdf_bust"):
            old = getattr(self, name)
            new = F.interpolate(old[None, None], size=(res, res, res), mode="trilinear", align_corners=True)[0, 0]
            setattr(self, name, nn.Parameter(new.contiguous()))
        self._vol = self._sdf2 = self._feat = None
        return True

    def prepare(self) -> None:
        """Stack (f_hair, grad f_hair, f_bust, grad f_bust) into one 8-channel volume and both feature
        grids into one, so each query is two ``grid_sample`` calls."""
        self._vol = torch.cat([self.sdf_hair[None], _central_gradient(self.sdf_hair),
                               self.sdf_bust[None], _central_gradient(self.sdf_bust)], 0)
        self._sdf2 = self._vol[[0, 4]]
        self._feat = torch.cat([self.feat_hair, self.feat_bust], 0)

    def _vols(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        if self._vol is None:
            self.prepare()
        return self._vol, self._sdf2, self._feat  # type: ignore[return-value]

    def forward(self, x: torch.Tensor, with_grad: bool = True) -> FieldOutput:
        vol, _, feat = self._vols()
        v, fe = _lookup(vol, x), _lookup(feat, x)
        f = self.cfg.feature_dim
        return FieldOutput(v[:, 0], v[:, 4], v[:, 1:4], v[:, 5:8], fe[:, :f], fe[:, f + 3:], torch.tanh(fe[:, f:f + 3]))

    def sdf(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        v = _lookup(self._vols()[1], x)
        return v[:, 0], v[:, 1]

    def bust_sdf_and_grad(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b = _lookup(self._vols()[0][4:8], x)
        return b[:, 0], b[:, 1:]

    def beta_at(self, x: torch.Tensor) -> torch.Tensor:
        f = self.cfg.feature_dim
        return torch.tanh(_lookup(self.feat_hair[f:], x))

    def colour(self, x, view, normal, feature):
        n = normal / normal.norm(dim=-1, keepdim=True).clamp_min(1e-6)
        inp = torch.cat([x, positional_encoding(view, self.cfg.pe_view), n, feature], -1)
        return torch.sigmoid(self.colour_net(inp))

    def regularisers(self) -> dict[str, torch.Tensor]:
        """``tv_hair``, ``tv_bust``: mean squared change of the finite-difference normal between
        neighbouring voxels (curvature smoothness) of each SDF grid; ``tv``: their sum."""
        vol = self._vols()[0]
        out = {}
        for name, g in (("tv_hair", vol[1:4]), ("tv_bust", vol[5:8])):
            out[name] = sum(((g.narrow(a + 1, 1, g.shape[a + 1] - 1) - g.narrow(a + 1, 0, g.shape[a + 1] - 1)) ** 2).mean()
                            for a in range(3))
        out["tv"] = out["tv_hair"] + out["tv_bust"]
        return out

    def param_groups(self, lr: float, lr_grid: float) -> list[dict]:
        grids = [self.sdf_hair, self.sdf_bust, self.feat_hair, self.feat_bust]
        ids = {id(p) for p in grids}
        rest = [p for p in self.parameters() if id(p) not in ids]
        return [{"params": grids, "lr": lr_grid, "base_lr": lr_grid},
                {"params": rest, "lr": lr * 10, "base_lr": lr * 10}]
