"""View-aware ribbon geometry for strands (supplement, "Soft rendering", S_gen = S +- [N_XY, 0]).

Every strand point S_j is duplicated into a left and a right vertex, offset by +-half_width along
the normal of the strand's projection onto the camera's XY plane (camera frame, OpenCV: x right,
y down, z forward), so that the quads face the camera whatever the strand's direction in 3D. The
official code offsets by +-0.0005 m (a 1 mm wide ribbon). Like the official code the normal is
taken in the camera's XY plane (orthographic approximation of the screen normal), not through the
perspective projection; the two agree to first order in (strand offset from the optical axis) / depth.
"""

from __future__ import annotations

import torch

from hairlib.geometry.cameras import CameraBatch

_EPS = 1e-12


def strand_tangents(strands: torch.Tensor) -> torch.Tensor:
    """(N, L, 3) polylines -> (N, L, 3) un-normalised tangents: central differences inside,
    one-sided differences at both ends."""
    if strands.dim() != 3 or strands.shape[-1] != 3 or strands.shape[1] < 2:
        raise ValueError(f"strands must be (N, L>=2, 3), got shape {tuple(strands.shape)}")
    t = torch.empty_like(strands)
    t[:, 1:-1] = strands[:, 2:] - strands[:, :-2]
    t[:, 0] = strands[:, 1] - strands[:, 0]
    t[:, -1] = strands[:, -1] - strands[:, -2]
    return t


def strand_faces(n_strands: int, n_points: int, device: torch.device | str | None = None
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Triangle indices of the ribbons of ``n_strands`` strands of ``n_points`` points.

    Vertex numbering: strand i, point j, side s (0 = +normal, 1 = -normal) is vertex
    ``(i * L + j) * 2 + s``. Segment (i, j) -> two triangles, 2 * ((i * (L - 1)) + j) + {0, 1}.
    Returns faces (F, 3) int64, face_strand (F,) int64, face_segment (F,) int64 (j in [0, L-2]),
    with F = 2 N (L - 1).
    """
    N, L = int(n_strands), int(n_points)
    i = torch.arange(N, device=device)[:, None]
    j = torch.arange(L - 1, device=device)[None, :]
    a = (i * L + j) * 2  # left vertex of point j
    l0, r0, l1, r1 = a, a + 1, a + 2, a + 3
    t1 = torch.stack([l0, r0, r1], -1)
    t2 = torch.stack([l0, r1, l1], -1)
    faces = torch.stack([t1, t2], -2).reshape(-1, 3)
    face_strand = i.expand(N, L - 1).repeat_interleave(2, dim=1).reshape(-1)
    face_segment = j.expand(N, L - 1).repeat_interleave(2, dim=1).reshape(-1)
    return faces, face_strand, face_segment


def strand_quads(strands: torch.Tensor, cams: CameraBatch, half_width: float
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Camera-facing ribbons (two triangles per segment) around strands.

    Args:
        strands: (N, L, 3) strand points, world frame, scene units (metres).
        cams: CameraBatch holding one view (the ribbons face that camera).
        half_width: half the ribbon width, scene units (official: 0.0005 m).
    Returns:
        verts: (N * L * 2, 3) world-frame vertices (differentiable in ``strands``);
        faces: (F, 3) int64 with F = 2 N (L - 1), see :func:`strand_faces` for the numbering;
        face_strand: (F,) strand index of each face; face_segment: (F,) segment index j
        (the face lies between points j and j + 1).
    A tangent along the optical axis has no XY normal: its offset falls back to camera x.
    """
    if len(cams) != 1:
        raise ValueError(f"strand_quads: expected a CameraBatch with one view, got {len(cams)}")
    if not half_width > 0:
        raise ValueError(f"strand_quads: half_width must be > 0 (scene units), got {half_width}")
    N, L, _ = strands.shape
    R = cams.R[0].to(strands.dtype)
    t_cam = strand_tangents(strands) @ R.T  # (N, L, 3) camera frame
    tx, ty = t_cam[..., 0], t_cam[..., 1]
    norm = torch.sqrt(tx * tx + ty * ty + _EPS)
    degenerate = (tx.abs() + ty.abs()) < 1e-9
    nx = torch.where(degenerate, torch.ones_like(tx), -ty / norm)
    ny = torch.where(degenerate, torch.zeros_like(ty), tx / norm)
    n_cam = torch.stack([nx, ny, torch.zeros_like(nx)], -1)  # (N, L, 3) unit normal in camera XY
    offset = half_width * (n_cam @ R)  # back to the world frame (R^T n)
    verts = torch.stack([strands + offset, strands - offset], dim=2).reshape(N * L * 2, 3)
    faces, face_strand, face_segment = strand_faces(N, L, device=strands.device)
    return verts, faces, face_strand, face_segment


def strand_inside_edges(n_strands: int, n_points: int, device: torch.device | str | None = None) -> torch.Tensor:
    """(F, E, 2) vertex pairs (E = 3, or 4 for one-segment strands): the ribbon outline edges that the inside distance of each face of
    :func:`strand_faces` is measured to (``soft_rasterize(inside_edges=...)``).

    PyTorch3D measures a pixel's distance to the edges of its own triangle, so the quad's diagonal
    and the joints between consecutive segments would read as edges (p = 1/2 there, a visible seam
    down every ribbon). The ribbon's real outline is its two long sides and the caps at the strand's
    two ends; unused slots repeat a side (duplicates change nothing).
    """
    N, L = int(n_strands), int(n_points)
    i = torch.arange(N, device=device)[:, None]
    j = torch.arange(L - 1, device=device)[None, :].expand(N, L - 1)
    a = (i * L + j) * 2
    l0, r0, l1, r1 = a, a + 1, a + 2, a + 3
    left = torch.stack([l0, l1], -1)
    right = torch.stack([r0, r1], -1)
    cap0 = torch.where((j == 0)[..., None], torch.stack([l0, r0], -1), left)
    cap1 = torch.where((j == L - 2)[..., None], torch.stack([l1, r1], -1), right)
    if L > 2:  # a segment has at most one strand end: one cap slot (E = 3)
        cap = torch.where((j == L - 2)[..., None], cap1, cap0)
        e = torch.stack([left, right, cap], -2)
    else:
        e = torch.stack([left, right, cap0, cap1], -2)  # (N, L-1, 4, 2)
    return e.repeat_interleave(2, dim=1).reshape(N * (L - 1) * 2, e.shape[-2], 2)
