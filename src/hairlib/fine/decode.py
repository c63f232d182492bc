"""Differentiable decoding and placement of strands from the latent texture (torch, end to end).

Each iteration samples N of the fixed roots (``num_roots`` area-uniform samples over the scalp faces
of the fitted head, drawn once; the official code: 1900 of 100k, spread evenly over the faces), reads
their latent codes bilinearly from Z_geom at the roots' UV, decodes them with the frozen strand VAE G
into (N, L, 3) strands in the TBN frame of each root's scalp face (metres, root at 0, axes t, b, n of
:mod:`hairlib.prior.alignment`) and places them in the world: p = root + R_f^T p_local.

Everything is in metres in the world frame of the scene (a metric scene; for a scene in SfM units the
fitted head is first converted to metres with ``head/transform.json``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

from hairlib.head.model import HeadModel
from hairlib.prior.alignment import scalp_frames

from .texture import sample_texture


def load_fitted_head(head_dir: str | Path) -> tuple[HeadModel, np.ndarray]:
    """The head model and the fitted vertices (V, 3) in metres from ``results/{subject}/head/``.

    ``head.obj`` holds the fitted vertices in scene units in the model's vertex order; the model is the
    bundled template unless ``fit.json`` names a FLAME file that still exists.
    """
    import json

    from hairlib.head import points_to_metres
    from hairlib.head.template import template_head
    from hairlib.io.meshes import read_mesh

    head_dir = Path(head_dir)
    if not (head_dir / "head.obj").is_file():
        raise ValueError(f"{head_dir}: no head.obj (run the head fit first)")
    model = template_head()
    fit = json.loads((head_dir / "fit.json").read_text()) if (head_dir / "fit.json").is_file() else {}
    name = str(fit.get("model", ""))
    if name and name != model.name and Path(name).is_file():
        from hairlib.head.loading import load_head_model

        model = load_head_model(name)
    verts = np.asarray(read_mesh(head_dir / "head.obj").vertices, np.float64)
    if verts.shape != model.v_template.shape:
        raise ValueError(f"{head_dir}/head.obj: {len(verts)} vertices, the head model {model.name!r} has "
                         f"{len(model.v_template)}")
    return model, points_to_metres(verts, head_dir)


@dataclass
class ScalpRoots:
    """Fixed roots on the scalp of the fitted head (tensors on one device).

    Attributes:
        points: (M, 3) world positions, metres.
        uv: (M, 2) scalp UV in [0, 1].
        rotations: (M, 3, 3) world-to-local rotations of the roots' scalp faces (rows t, b, n).
        face: (M,) int64 row of each root's face in the scalp-face table (0..Fs-1).
        num_faces: Fs.
    """

    points: torch.Tensor
    uv: torch.Tensor
    rotations: torch.Tensor
    face: torch.Tensor
    num_faces: int

    def to(self, device) -> "ScalpRoots":
        return ScalpRoots(self.points.to(device), self.uv.to(device), self.rotations.to(device),
                          self.face.to(device), self.num_faces)

    def subset(self, idx: torch.Tensor) -> "ScalpRoots":
        return ScalpRoots(self.points[idx], self.uv[idx], self.rotations[idx], self.face[idx], self.num_faces)


def sample_scalp_roots(head: HeadModel, vertices: np.ndarray, num_roots: int, seed: int = 0) -> ScalpRoots:
    """``num_roots`` area-uniform random points on the scalp faces of ``head`` at ``vertices`` (metres)."""
    frames = scalp_frames(head, vertices)
    faces = head.f[head.scalp_faces]
    tri, uv_tri = frames.triangles, head.scalp_uv[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    rng = np.random.default_rng(seed)
    f = rng.choice(len(tri), int(num_roots), p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(num_roots)), rng.random(num_roots)
    bary = np.stack([1 - r1, r1 * (1 - r2), r1 * r2], 1)
    pts = np.einsum("nk,nkc->nc", bary, tri[f])
    uv = np.einsum("nk,nkc->nc", bary, uv_tri[f])
    return ScalpRoots(torch.as_tensor(pts, dtype=torch.float32), torch.as_tensor(uv, dtype=torch.float32),
                      torch.as_tensor(frames.rotations[f], dtype=torch.float32), torch.as_tensor(f, dtype=torch.int64),
                      len(tri))


def even_root_indices(roots: ScalpRoots, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """(n',) indices of ``n`` roots spread evenly over the scalp faces (the official sampler): with
    n >= Fs every face gives n // Fs roots and n % Fs random faces one more, each drawn at random among
    the face's roots (a face with fewer roots gives all of them, so n' <= n); with n < Fs, n random roots."""
    m = len(roots.points)
    dev = roots.points.device
    if n >= m:
        return torch.arange(m, device=dev)
    Fs = roots.num_faces
    if n < Fs:
        return torch.randperm(m, generator=generator)[:n].to(dev)
    per = torch.full((Fs,), n // Fs, dtype=torch.int64)
    per[torch.randperm(Fs, generator=generator)[: n % Fs]] += 1
    key = torch.rand(m, generator=generator)
    face = roots.face.cpu()
    order = torch.argsort(face.double() + key.double() * 0.5)  # by face, random within a face
    f_sorted = face[order]
    start = torch.searchsorted(f_sorted, torch.arange(Fs))
    rank = torch.arange(m) - start[f_sorted]
    return order[rank < per[f_sorted]].to(dev)


class StrandDecoder(nn.Module):
    """Z_geom + roots -> world strands, differentiable in Z (the VAE G is frozen: no parameter grads).

    Args:
        vae: the strand VAE (``decode(z (B, C)) -> (B, L, 3)`` metres, TBN frame).
        roots: the fixed scalp roots.
        chunk: strands decoded per call of G (bounds memory).
    """

    def __init__(self, vae: nn.Module, roots: ScalpRoots, chunk: int = 8192, compile: bool = False) -> None:
        super().__init__()
        self.vae = vae.eval()
        for p in self.vae.parameters():
            p.requires_grad_(False)
        self.roots = roots
        self.chunk = int(chunk)
        self._compiled = torch.compile(self.vae.decode, dynamic=False) if compile else None

    def _decode(self, z: torch.Tensor) -> torch.Tensor:
        """G on one chunk: through ``torch.compile`` while gradients are recorded (the training
        iterations, one fixed shape), eagerly otherwise (export, with other chunk sizes)."""
        if self._compiled is not None and torch.is_grad_enabled():
            try:
                return self._compiled(z)
            except Exception as exc:  # noqa: BLE001 - re-raised naming the config key
                raise RuntimeError(f"config key 'fine.compile_decoder': torch.compile of the strand decoder failed "
                                   f"({type(exc).__name__}: {exc}); set it to false to decode eagerly") from exc
        return self.vae.decode(z)

    def decode_codes(self, z: torch.Tensor, roots: ScalpRoots) -> torch.Tensor:
        """(N, C) codes at ``roots`` (N of them) -> (N, L, 3) world strands, metres."""
        parts = [self._decode(z[a:a + self.chunk]) for a in range(0, len(z), self.chunk)]
        local = torch.cat(parts, 0).to(z.dtype)
        return place_strands(local, roots.rotations.to(z.dtype), roots.points.to(z.dtype))

    def forward(self, Z_geom: torch.Tensor, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Strands at the roots ``idx``: (N, L, 3) world metres, and their codes (N, C)."""
        r = self.roots.subset(idx)
        z = sample_texture(Z_geom, r.uv.to(Z_geom.dtype))
        return self.decode_codes(z, r), z


def place_strands(local: torch.Tensor, rotations: torch.Tensor, roots: torch.Tensor) -> torch.Tensor:
    """Torch ``unalign_strands``: (N, L, 3) local (TBN, metres) -> world roots[:, None] + R^T local.

    rotations: (N, 3, 3) world-to-local (rows t, b, n); roots (N, 3) world metres."""
    return roots[:, None, :] + torch.einsum("nji,nlj->nli", rotations, local)
