"""Strand VAE (supplement, "Hair strand parametric model"): encoder E, decoder G, loss.

* E: a 1D ResNet over the L = 100 points (ResNet-50 topology -- bottleneck blocks
  [3, 4, 6, 3] -- in the ``paper`` profile, basic blocks in ``preview``/``test``; BatchNorm
  as in ResNet in ``paper`` and ``test``, with running statistics in eval mode so that a
  trained encoder codes each strand independently of its batch; no normalisation in
  ``preview``, see :data:`_NORM`). Its input has 6 channels: the points p_l and the
  offsets d_l scaled by (L - 1) (zero-padded at the tip). The last feature map is flattened
  (``enc_pool="flatten"``), not averaged, so that the code keeps where along the strand each
  feature is. The ``preview`` encoder has three stages (two stride-2 steps), so it flattens a
  map of 25 positions: a fourth stage (13 positions, one per ~8 points) aliases the waves of
  long strands, whose 4-8 cm period spans 9-18 points, and the encoder then shrinks their
  amplitude (see the profile's comment in ``train_vae``). Output: z_mu and z_logsigma (log of
  z_sigma) in R^64.
* G: a modulated SIREN (Mehta et al. 2021, as in Neural Strands): a modulator MLP on z
  gives per-layer modulations alpha_k; a synthesis SIREN maps the normalised offset index
  x_l = l / (L - 1) (l = 0 .. L - 2) to the offset d_l; points p_1 = 0, p_l = sum_{j<l} d_j.
  G's output is (L - 1) d_l, an O(1) value for a strand of O(1) internal length.
* Loss, per strand, summed over l and averaged over the batch:
  L_data = sum_l ||p^_l - p_l||^2 + lambda_d (1 - b^_l . b_l) + lambda_c ||g^_l - g_l||^2,
  b_l = d_l / ||d_l||, curvature g_l = ||b_l x b_{l+1}||, and L_VAE = L_data + lambda_KL KL.

Units: aligned strands come in metres; the model works internally in ``point_scale``
units (default 10: decimetres) so that a 2 mm error weighs 4e-4 per point against the
unit-free orientation / curvature terms and the KL term; ``encode``/``decode`` take and
return metres.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

LATENT_DIM = 64
LAMBDA_D, LAMBDA_C, LAMBDA_KL = 0.05, 1.0, 1e-4
LOGSIGMA_INIT = -5.0  # initial bias of the encoder's log-sigma output

DEFAULT_MODEL: dict[str, Any] = {
    "num_points": 100, "latent_dim": LATENT_DIM, "point_scale": 10.0,
    "enc_block": "basic", "enc_layers": [1, 1, 1, 1], "enc_widths": [32, 64, 128, 128], "enc_pool": "flatten",
    "enc_norm": "batch",
    "dec_layers": 5, "dec_width": 128, "w0": 30.0, "w0_hidden": 1.0,
}


# -------------------------------------------------------------------- encoder
#: Encoder normalisation layers. "batch" (ResNet's own; running statistics in eval mode, so a
#: strand's code never depends on its batch after training) keeps each strand's amplitude --
#: its length -- which "group" normalises away at every layer (measured: 6.8 mm vs 12 mm
#: held-out error after 800 steps). "none" (residual blocks without normalisation) is the
#: preview encoder: with 3-4 blocks of 16-128 channels it trains stably (wider ones diverged or
#: trained worse), and it drops the noise of per-batch
#: statistics, which capped BatchNorm's training accuracy (measured on the preview data, 6000
#: steps of 128: held-out 2.4 / 3.5 / 4.4 mm straight / wavy / curly against 3.3 / 4.1 / 4.6
#: with BatchNorm, whose reconstructions in training mode were 7.0 mm against 4.0 in eval mode).
_NORM = {"batch": lambda c: nn.BatchNorm1d(c), "group": lambda c: nn.GroupNorm(min(8, c), c),
         "none": lambda c: nn.Identity()}


class _Basic(nn.Module):
    expansion = 1

    def __init__(self, cin: int, width: int, stride: int, norm: str = "batch") -> None:
        super().__init__()
        _norm = _NORM[norm]
        cout = width * self.expansion
        self.body = nn.Sequential(
            nn.Conv1d(cin, width, 3, stride, 1, bias=False), _norm(width), nn.ReLU(inplace=True),
            nn.Conv1d(width, cout, 3, 1, 1, bias=False), _norm(cout))
        self.skip = (nn.Sequential(nn.Conv1d(cin, cout, 1, stride, bias=False), _norm(cout))
                     if stride != 1 or cin != cout else nn.Identity())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.body(x) + self.skip(x))


class _Bottleneck(_Basic):
    expansion = 4

    def __init__(self, cin: int, width: int, stride: int, norm: str = "batch") -> None:
        nn.Module.__init__(self)
        _norm = _NORM[norm]
        cout = width * self.expansion
        self.body = nn.Sequential(
            nn.Conv1d(cin, width, 1, bias=False), _norm(width), nn.ReLU(inplace=True),
            nn.Conv1d(width, width, 3, stride, 1, bias=False), _norm(width), nn.ReLU(inplace=True),
            nn.Conv1d(width, cout, 1, bias=False), _norm(cout))
        self.skip = (nn.Sequential(nn.Conv1d(cin, cout, 1, stride, bias=False), _norm(cout))
                     if stride != 1 or cin != cout else nn.Identity())


class StrandEncoder(nn.Module):
    """E: (B, 6, L) features -> (z_mu, z_logsigma), each (B, latent_dim)."""

    def __init__(self, block: str, layers: list[int], widths: list[int], latent_dim: int,
                 pool: str = "mean", num_points: int = 100, norm: str = "batch") -> None:
        super().__init__()
        if (block not in ("basic", "bottleneck") or len(layers) != len(widths) or not layers
                or pool not in ("mean", "flatten") or norm not in _NORM):
            raise ValueError(f"prior/vae.py: bad encoder spec block={block!r} layers={layers} widths={widths} "
                             f"pool={pool!r} norm={norm!r}")
        _norm = _NORM[norm]
        cls = _Basic if block == "basic" else _Bottleneck
        self.stem = nn.Sequential(nn.Conv1d(6, widths[0], 5, 1, 2, bias=False), _norm(widths[0]), nn.ReLU(inplace=True))
        stages, cin = [], widths[0]
        for i, (n, w) in enumerate(zip(layers, widths)):
            for j in range(n):
                stages.append(cls(cin, w, 2 if (j == 0 and i > 0) else 1, norm))
                cin = w * cls.expansion
        self.stages = nn.Sequential(*stages)
        self.pool = pool
        n_out = num_points
        for _ in range(len(layers) - 1):
            n_out = (n_out - 1) // 2 + 1  # length after each stride-2 stage
        self.head = nn.Linear(cin * (n_out if pool == "flatten" else 1), 2 * latent_dim)
        nn.init.zeros_(self.head.bias)
        self.head.weight.data.mul_(0.1)
        # start with small posterior noise (sigma = e^-5): with sigma ~ 1 the decoder sees
        # mostly noise early on and the weak KL weight (1e-4) never forces it back up
        self.head.bias.data[latent_dim:] = LOGSIGMA_INIT

    def forward(self, feats: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.stages(self.stem(feats))
        h = h.mean(dim=2) if self.pool == "mean" else h.flatten(1)
        mu, logsigma = self.head(h).chunk(2, dim=1)
        return mu, logsigma.clamp(-12.0, 4.0)


# -------------------------------------------------------------------- decoder
class ModulatedSiren(nn.Module):
    """G: z (B, D) -> offsets (B, L - 1, 3) in internal units.

    Synthesis layer k: y_k = alpha_k * sin(w_k (W_k y_{k-1} + b_k)) with w_1 = ``w0`` and
    w_k = ``w0_hidden`` after (SIREN's scaled init); alpha_k = ReLU(V_k [a_{k-1}, z] + c_k)
    from the modulator MLP (a_0 = z). A final linear layer gives the 3D offset.
    """

    def __init__(self, latent_dim: int, num_layers: int, width: int, num_offsets: int,
                 w0: float = 30.0, w0_hidden: float = 1.0) -> None:
        super().__init__()
        if num_layers < 1 or width < 1:
            raise ValueError(f"prior/vae.py: bad decoder spec layers={num_layers} width={width}")
        self.w = [w0] + [w0_hidden] * (num_layers - 1)
        self.synth = nn.ModuleList([nn.Linear(1 if k == 0 else width, width) for k in range(num_layers)])
        self.mod = nn.ModuleList([nn.Linear(latent_dim if k == 0 else width + latent_dim, width)
                                  for k in range(num_layers)])
        self.out = nn.Linear(width, 3)
        with torch.no_grad():
            for k, lin in enumerate(self.synth):  # SIREN init: w_k W_k x ~ U(-sqrt(6/n), sqrt(6/n)) after layer 1
                bound = 1.0 / lin.in_features if k == 0 else math.sqrt(6.0 / lin.in_features) / max(self.w[k], 1e-6)
                lin.weight.uniform_(-bound, bound)
            self.out.weight.mul_(0.1)
            self.out.bias.zero_()
        self.register_buffer("x", torch.linspace(0.0, 1.0, num_offsets + 1)[:-1].reshape(1, -1, 1), persistent=False)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        a = z
        y = self.x  # (1, L-1, 1) normalised index l / (L - 1), the same for every strand
        for k, (syn, mod) in enumerate(zip(self.synth, self.mod)):
            a = torch.relu(mod(a if k == 0 else torch.cat([a, z], dim=1)))
            # layer 1 sees only x_l, so sin(w_1 (W_1 x_l + b_1)) is computed once, (1, L-1, width), and
            # broadcast over the batch by alpha_1; w_k = 1 skips its multiply (~15 % faster steps on the CPU)
            u = syn(y)
            y = a[:, None, :] * torch.sin(u if self.w[k] == 1.0 else self.w[k] * u)
        return self.out(y)


# ------------------------------------------------------------------ geometry
def unit_tangents(points: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """b_l = d_l / ||d_l||, (B, L - 1, 3) from (B, L, 3) points."""
    d = points[:, 1:] - points[:, :-1]
    return d / torch.sqrt((d * d).sum(-1, keepdim=True) + eps)


def curvatures(points: torch.Tensor) -> torch.Tensor:
    """g_l = ||b_l x b_{l+1}||, (B, L - 2), unit-free (sine of the turning angle)."""
    b = unit_tangents(points)
    c = torch.cross(b[:, :-1], b[:, 1:], dim=-1)
    return torch.sqrt((c * c).sum(-1) + 1e-12)


def strand_features(points: torch.Tensor) -> torch.Tensor:
    """(B, 6, L) encoder input from (B, L, 3) internal-unit points: p_l and (L-1) d_l."""
    d = torch.zeros_like(points)
    d[:, :-1] = (points[:, 1:] - points[:, :-1]) * (points.shape[1] - 1)
    return torch.cat([points, d], dim=2).transpose(1, 2)


def kl_divergence(mu: torch.Tensor, logsigma: torch.Tensor) -> torch.Tensor:
    """(B,) KL(N(mu, sigma^2) || N(0, I)) summed over the latent dimensions."""
    return 0.5 * (mu * mu + torch.exp(2 * logsigma) - 1.0 - 2 * logsigma).sum(1)


def data_terms(pred: torch.Tensor, target: torch.Tensor) -> dict[str, torch.Tensor]:
    """Per-strand (B,) sums of the three L_data terms (unweighted), internal units."""
    pos = ((pred - target) ** 2).sum((1, 2))
    dirs = (1.0 - (unit_tangents(pred) * unit_tangents(target)).sum(-1)).sum(1)
    curv = ((curvatures(pred) - curvatures(target)) ** 2).sum(1)
    return {"pos": pos, "dir": dirs, "curv": curv}


# ---------------------------------------------------------------------- model
class StrandVAE(nn.Module):
    """Strand VAE; ``config`` keys as :data:`DEFAULT_MODEL`. Public tensors are metres, TBN frame."""

    def __init__(self, config: dict[str, Any] | None = None) -> None:
        super().__init__()
        cfg = {**DEFAULT_MODEL, **(config or {})}
        unknown = set(cfg) - set(DEFAULT_MODEL)
        if unknown:
            raise ValueError(f"prior/vae.py: unknown model config keys {sorted(unknown)}")
        self.config = cfg
        self.num_points = int(cfg["num_points"])
        self.latent_dim = int(cfg["latent_dim"])
        self.point_scale = float(cfg["point_scale"])
        self.encoder = StrandEncoder(cfg["enc_block"], list(cfg["enc_layers"]), list(cfg["enc_widths"]), self.latent_dim,
                                    str(cfg["enc_pool"]), self.num_points, str(cfg["enc_norm"]))
        self.decoder = ModulatedSiren(self.latent_dim, int(cfg["dec_layers"]), int(cfg["dec_width"]),
                                      self.num_points - 1, float(cfg["w0"]), float(cfg["w0_hidden"]))

    def _check(self, points: torch.Tensor) -> None:
        if points.ndim != 3 or points.shape[1:] != (self.num_points, 3):
            raise ValueError(f"prior/vae.py: strands must be (B, {self.num_points}, 3), got {tuple(points.shape)}")

    def encode(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, L, 3) aligned strands (metres, root at 0) -> z_mu, z_logsigma (B, 64).

        In eval mode (BatchNorm running statistics) each strand's code is independent of the
        rest of the batch; :func:`encode_strands` switches to eval mode for the call."""
        self._check(points)
        return self.encoder(strand_features((points - points[:, :1]) * self.point_scale))

    def decode_internal(self, z: torch.Tensor) -> torch.Tensor:
        # G predicts (L - 1) d_l: O(1) values for a strand of O(1) internal length, so that
        # Adam's absolute step sizes suit the output layer (raw offsets are ~1e-2 units)
        d = self.decoder(z) / (self.num_points - 1)
        return torch.cat([torch.zeros_like(d[:, :1]), torch.cumsum(d, dim=1)], dim=1)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """(B, 64) latent codes -> (B, L, 3) strands, metres, p_1 = 0."""
        if z.ndim != 2 or z.shape[1] != self.latent_dim:
            raise ValueError(f"prior/vae.py: z must be (B, {self.latent_dim}), got {tuple(z.shape)}")
        return self.decode_internal(z) / self.point_scale

    def forward(self, points: torch.Tensor, sample: bool | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Reconstruct (B, L, 3) metres; z = mu + eps sigma in training (``sample``), mu otherwise.

        Returns (reconstruction metres, z_mu, z_logsigma).
        """
        mu, logsigma = self.encode(points)
        sample = self.training if sample is None else sample
        z = mu + torch.randn_like(mu) * torch.exp(logsigma) if sample else mu
        return self.decode(z), mu, logsigma

    def loss(self, points: torch.Tensor, *, lambda_d: float = LAMBDA_D, lambda_c: float = LAMBDA_C,
             lambda_kl: float = LAMBDA_KL) -> dict[str, torch.Tensor]:
        """L_VAE on a batch of (B, L, 3) metre strands: dict of batch means total, pos, dir, curv, kl."""
        self._check(points)
        target = (points - points[:, :1]) * self.point_scale
        mu, logsigma = self.encoder(strand_features(target))
        z = mu + torch.randn_like(mu) * torch.exp(logsigma) if self.training else mu
        terms = {k: v.mean() for k, v in data_terms(self.decode_internal(z), target).items()}
        terms["kl"] = kl_divergence(mu, logsigma).mean()
        terms["total"] = terms["pos"] + lambda_d * terms["dir"] + lambda_c * terms["curv"] + lambda_kl * terms["kl"]
        return terms


def load_strand_vae(path: str | Path, device: str | torch.device = "cpu") -> StrandVAE:
    """Load ``strand_vae.pt`` (written by ``train_strand_vae``) in eval mode on ``device``."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such strand VAE file")
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # noqa: BLE001
        raise ValueError(f"{path}: cannot load strand VAE ({type(exc).__name__}: {exc})") from exc
    if not isinstance(state, dict) or "model" not in state or "model_config" not in state:
        raise ValueError(f"{path}: not a strand VAE file (needs keys 'model' and 'model_config')")
    vae = StrandVAE(state["model_config"])
    vae.load_state_dict(state["model"])
    return vae.to(device).eval()


@torch.no_grad()
def encode_strands(vae: StrandVAE, local_strands: np.ndarray, batch: int = 4096) -> np.ndarray:
    """z = z_mu of (N, L, 3) aligned strands (metres) as an (N, 64) float32 array."""
    arr = np.asarray(local_strands, dtype=np.float32)
    if arr.ndim != 3 or arr.shape[1:] != (vae.num_points, 3):
        raise ValueError(f"prior/vae.py: local_strands must be (N, {vae.num_points}, 3), got {arr.shape}")
    dev = next(vae.parameters()).device
    out = np.zeros((len(arr), vae.latent_dim), np.float32)
    was_training = vae.training
    vae.eval()
    try:
        for a in range(0, len(arr), max(1, int(batch))):
            out[a:a + batch] = vae.encode(torch.from_numpy(arr[a:a + batch]).to(dev))[0].cpu().numpy()
    finally:
        vae.train(was_training)
    return out


@torch.no_grad()
def decode_latents(vae: StrandVAE, z: np.ndarray, batch: int = 4096) -> np.ndarray:
    """(N, 64) codes -> (N, L, 3) float32 aligned strands, metres."""
    arr = np.asarray(z, dtype=np.float32)
    dev = next(vae.parameters()).device
    out = np.zeros((len(arr), vae.num_points, 3), np.float32)
    for a in range(0, len(arr), max(1, int(batch))):
        out[a:a + batch] = vae.decode(torch.from_numpy(arr[a:a + batch]).to(dev)).cpu().numpy()
    return out
