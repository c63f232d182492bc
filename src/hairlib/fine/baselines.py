"""The two no-learning floors of the ablation table.

* ``prior_sample``: an unconditioned sample Z_LR of the diffusion prior (Heun sampler), decoded on
  the fitted scalp (:func:`hairlib.prior.textures.texture_to_random_strands`);
* ``field_trace``: strands grown from scalp roots along the orientation field beta while inside f_hair
  (step ``step`` metres, the sign of beta chosen to continue the previous direction, the first
  direction the scalp normal), then resampled to L points.
"""

from __future__ import annotations

import numpy as np
import torch

from hairlib.coarse.grids import SDFGrid
from hairlib.io.strandset import StrandSet, resample_strands

from .decode import ScalpRoots


@torch.no_grad()
def prior_sample(D, vae, head, vertices: np.ndarray, num_strands: int, seed: int = 0, num_steps: int = 18) -> StrandSet:
    """One unconditioned diffusion sample on the fitted scalp: ``num_strands`` world strands, metres."""
    from hairlib.prior.sampler import edm_sampler
    from hairlib.prior.textures import texture_to_random_strands

    gen = torch.Generator().manual_seed(int(seed))
    z = edm_sampler(D, (1, int(vae.latent_dim), 32, 32), num_steps=num_steps, generator=gen)[0]
    z = z * float(getattr(D, "latent_scale", 1.0))
    return texture_to_random_strands(z, np.ones(z.shape[-2:], bool), head, vertices, vae, num_strands=num_strands,
                                     grid_resolution=256, offset=(4, 4), seed=seed)


@torch.no_grad()
def field_trace(roots: ScalpRoots, f_hair: SDFGrid, *, step: float = 0.002, max_length: float = 0.6,
                num_points: int = 100, inertia: float = 0.5) -> StrandSet:
    """Grow one strand per root along beta inside f_hair (world, metres).

    Args:
        roots: starting points and their scalp frames (row 3 of each rotation = outward normal).
        step: integration step, metres; max_length: cap on a strand's length, metres.
        inertia: the new direction is normalise(inertia * previous + (1 - inertia) * +-beta).
    Returns:
        strands with at least 2 points inside the hair volume (others dropped), resampled to
        ``num_points`` points.
    """
    p = roots.points.to(f_hair.device).clone()
    d = roots.rotations[:, 2].to(p).clone()
    alive = torch.ones(len(p), dtype=torch.bool, device=p.device)
    path = [p.clone()]
    n_alive = torch.ones(len(p), dtype=torch.int64, device=p.device)
    for _ in range(int(max_length / step)):
        b = f_hair.beta(p)
        b = torch.where(((b * d).sum(-1) < 0)[:, None], -b, b)
        d = inertia * d + (1 - inertia) * b
        d = d / d.norm(dim=-1, keepdim=True).clamp_min(1e-9)
        q = p + step * d
        # leave the volume once a step ends outside (the root may sit just outside: allow 2 steps)
        outside = f_hair.query(q) > 0
        if len(path) > 2:
            alive &= ~outside
        p = torch.where(alive[:, None], q, p)
        n_alive += alive.long()
        path.append(p.clone())
        if not bool(alive.any()):
            break
    P = torch.stack(path, 1).cpu().numpy()
    counts = n_alive.cpu().numpy()
    keep = np.flatnonzero(counts >= 2)
    ss = StrandSet.from_list([P[i, : counts[i]] for i in keep])
    return resample_strands(ss, num_points) if ss.num_strands else ss
