"""Differentiable FLAME-style linear blend skinning (LBS) in torch.

The maths follows FLAME (Li et al., SIGGRAPH Asia 2017) / SMPL, named as there:

    v_shaped = v_template + shapedirs @ betas                 (shape blendshapes B_S)
    J        = J_regressor @ v_shaped                          (joint locations)
    R_k      = Rodrigues(theta_k)                              (per-joint rotations)
    pose_feature = vec(R_k - I) for the non-root joints k >= 1 (FLAME: 4 x 9 = 36)
    v_posed  = v_shaped + posedirs @ pose_feature              (pose correctives B_P)
    G_k      = prod over the chain of [R_j | J_j - J_parent(j)] (forward kinematics)
    A_k      = G_k with the rest-pose joint removed: A_k = G_k [I | -J_k]
    v        = sum_k weights[:, k] A_k v_posed                 (skinning W)

hairlib adds a similarity on top, so the fitted head lives in the scene's world frame:

    vertices = scale * v + transl

Frames: the model frame is FLAME's (metres, +y up, +z face direction, +x the subject's
left); ``transl`` and the output are in the world frame of the scene (metres). The global
rotation ``pose[:, :3]`` rotates about the root joint J_0, as in FLAME.
"""

from __future__ import annotations

import numpy as np
import torch

from hairlib.head.model import HeadModel


def batch_rodrigues(rot_vecs: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """Axis-angle (N, 3) radians -> rotation matrices (N, 3, 3) (Rodrigues' formula).

    Differentiable everywhere including theta = 0 (the angle is computed with ``eps``
    inside the norm, as in SMPL-X's ``batch_rodrigues``).
    """
    if rot_vecs.ndim != 2 or rot_vecs.shape[1] != 3:
        raise ValueError(f"head/lbs.py batch_rodrigues: expected (N, 3) axis-angle, got {tuple(rot_vecs.shape)}")
    angle = torch.sqrt((rot_vecs * rot_vecs).sum(1, keepdim=True) + eps)  # (N, 1)
    axis = rot_vecs / angle
    cos = torch.cos(angle)[:, :, None]
    sin = torch.sin(angle)[:, :, None]
    rx, ry, rz = axis[:, 0], axis[:, 1], axis[:, 2]
    zeros = torch.zeros_like(rx)
    K = torch.stack([zeros, -rz, ry, rz, zeros, -rx, -ry, rx, zeros], dim=1).view(-1, 3, 3)
    ident = torch.eye(3, dtype=rot_vecs.dtype, device=rot_vecs.device)[None]
    return ident + sin * K + (1.0 - cos) * torch.bmm(K, K)


def batch_rigid_transform(rot_mats: torch.Tensor, joints: torch.Tensor, parents: torch.Tensor
                          ) -> tuple[torch.Tensor, torch.Tensor]:
    """Forward kinematics over the kinematic tree.

    Args:
        rot_mats: (B, J, 3, 3) local joint rotations.
        joints: (B, J, 3) rest-pose joint locations, metres, model frame.
        parents: (J,) int64 parent of each joint, -1 for the root; parents[k] < k.
    Returns:
        posed_joints (B, J, 3) and A (B, J, 4, 4): the transforms that map rest-pose
        points to posed points for each joint (rest joint location removed).
    """
    B, J = joints.shape[:2]
    rel = joints.clone()
    rel[:, 1:] = joints[:, 1:] - joints[:, parents[1:]]
    top = torch.cat([rot_mats, rel[..., None]], dim=-1)  # (B, J, 3, 4)
    bottom = torch.zeros(B, J, 1, 4, dtype=joints.dtype, device=joints.device)
    bottom[..., 0, 3] = 1.0
    local = torch.cat([top, bottom], dim=-2)  # (B, J, 4, 4)
    chain = [local[:, 0]]
    for k in range(1, J):
        chain.append(chain[int(parents[k])] @ local[:, k])
    G = torch.stack(chain, dim=1)  # (B, J, 4, 4)
    posed_joints = G[:, :, :3, 3]
    # A_k = G_k - G_k [0 | J_k]: maps a rest-pose point x to G_k (x - J_k)
    corr = (G[:, :, :3, :3] @ joints[..., None])[..., 0]  # (B, J, 3)
    A = G.clone()
    A[:, :, :3, 3] = G[:, :, :3, 3] - corr
    return posed_joints, A


class HeadLayer(torch.nn.Module):
    """A HeadModel as a differentiable torch layer (FLAME LBS + similarity to the world).

    Buffers (float dtype ``dtype``, on ``device``): v_template (V, 3), shapedirs (V, 3, S),
    posedirs (9 (J - 1), 3 V) (FLAME's (V, 3, P) transposed as in SMPL-X), J_regressor
    (J, V), weights (V, J), faces (F, 3) int64, lmk_faces_idx (68,), lmk_bary_coords (68, 3).
    """

    def __init__(self, model: HeadModel, *, num_shape: int | None = None, dtype: torch.dtype = torch.float32,
                 device: torch.device | str = "cpu") -> None:
        super().__init__()
        if not isinstance(model, HeadModel):
            raise ValueError(f"head/lbs.py HeadLayer: expected a HeadModel, got {type(model).__name__}")
        S = model.num_shape if num_shape is None else int(num_shape)
        if not 0 <= S <= model.num_shape:
            raise ValueError(f"head/lbs.py HeadLayer: num_shape {S} outside [0, {model.num_shape}] "
                             f"(model {model.name!r} has {model.num_shape} shape components)")
        kt = model.kintree_table
        parents = kt[0].copy()
        if parents[0] != -1 or np.any(parents[1:] < 0) or np.any(parents[1:] >= np.arange(1, kt.shape[1])):
            raise ValueError(f"head/lbs.py HeadLayer: key 'kintree_table': joints must be ordered with parents "
                             f"before children and root first, got parents {parents.tolist()}")
        as_t = lambda a: torch.as_tensor(np.ascontiguousarray(a), dtype=dtype, device=device)  # noqa: E731
        V = len(model.v_template)
        self.num_shape = S
        self.num_joints = int(kt.shape[1])
        self.register_buffer("v_template", as_t(model.v_template))
        self.register_buffer("shapedirs", as_t(model.shapedirs[:, :, :S]))
        self.register_buffer("posedirs", as_t(model.posedirs.reshape(V * 3, -1).T))
        self.register_buffer("J_regressor", as_t(model.J_regressor))
        self.register_buffer("weights", as_t(model.weights))
        self.register_buffer("parents", torch.as_tensor(parents, dtype=torch.int64, device=device))
        self.register_buffer("faces", torch.as_tensor(model.f, dtype=torch.int64, device=device))
        self.register_buffer("lmk_faces_idx", torch.as_tensor(model.lmk_faces_idx, dtype=torch.int64, device=device))
        self.register_buffer("lmk_bary_coords", as_t(model.lmk_bary_coords))
        # J = J_regressor @ v_shaped is linear in betas: precomputed so a vertex subset needs no full mesh
        self.register_buffer("J_template", as_t(model.J_regressor @ model.v_template))
        self.register_buffer("J_shapedirs", as_t(np.einsum("jv,vcs->jcs", model.J_regressor, model.shapedirs[:, :, :S])))
        lmk_vid = np.unique(model.f[model.lmk_faces_idx])
        self.register_buffer("lmk_vertex_idx", torch.as_tensor(lmk_vid, dtype=torch.int64, device=device))
        local = np.searchsorted(lmk_vid, model.f[model.lmk_faces_idx])  # (68, 3) into lmk_vertex_idx
        self.register_buffer("lmk_local_faces", torch.as_tensor(local, dtype=torch.int64, device=device))

    def _check(self, name: str, x: torch.Tensor, B: int, width: int) -> torch.Tensor:
        if x.ndim != 2 or x.shape != (B, width):
            raise ValueError(f"head/lbs.py HeadLayer.forward: {name} must be ({B}, {width}), got {tuple(x.shape)}")
        return x.to(self.v_template.dtype)

    def forward(self, betas: torch.Tensor, pose: torch.Tensor | None = None, transl: torch.Tensor | None = None,
                scale: torch.Tensor | None = None, vertex_idx: torch.Tensor | None = None) -> torch.Tensor:
        """Posed, scaled, translated vertices.

        Args:
            betas: (B, S') shape coefficients, S' <= num_shape (missing ones are zero).
            pose: (B, J * 3) axis-angle per joint, radians (joint 0 = global rotation about
                J_0); None = rest pose.
            transl: (B, 3) world translation, metres; None = 0.
            scale: (B, 1) isotropic scale; None = 1.
            vertex_idx: optional (N,) int64: compute only these vertices (same values as
                the full mesh's, much cheaper; joints come from the precomputed regressor).
        Returns:
            (B, V, 3) vertices (or (B, N, 3) with ``vertex_idx``), metres, world frame.
        """
        if betas.ndim != 2 or betas.shape[1] > self.num_shape:
            raise ValueError(f"head/lbs.py HeadLayer.forward: betas must be (B, <= {self.num_shape}), "
                             f"got {tuple(betas.shape)}")
        B = betas.shape[0]
        dt = self.v_template.dtype
        betas = betas.to(dt)
        Sb = betas.shape[1]
        vt, sd, pd, W = self.v_template, self.shapedirs, self.posedirs, self.weights
        if vertex_idx is not None:
            vi = vertex_idx.to(device=vt.device, dtype=torch.int64)
            pcols = (vi[:, None] * 3 + torch.arange(3, device=vt.device)).reshape(-1)
            vt, sd, pd, W = vt[vi], sd[vi], pd[:, pcols], W[vi]
        v_shaped = vt[None] + torch.einsum("bs,vcs->bvc", betas, sd[:, :, :Sb])
        J = self.J_template[None] + torch.einsum("bs,jcs->bjc", betas, self.J_shapedirs[:, :, :Sb])
        nj = self.num_joints
        if pose is None:
            pose = torch.zeros(B, nj * 3, dtype=dt, device=betas.device)
        pose = self._check("pose", pose, B, nj * 3)
        rot_mats = batch_rodrigues(pose.reshape(-1, 3)).view(B, nj, 3, 3)
        ident = torch.eye(3, dtype=dt, device=betas.device)
        pose_feature = (rot_mats[:, 1:] - ident).reshape(B, -1)  # (B, 9 (J - 1))
        v_posed = v_shaped + (pose_feature @ pd).view(B, -1, 3)
        _, A = batch_rigid_transform(rot_mats, J, self.parents)
        T = torch.einsum("vj,bjmn->bvmn", W, A)  # (B, V, 4, 4)
        verts = (T[:, :, :3, :3] @ v_posed[..., None])[..., 0] + T[:, :, :3, 3]
        if scale is not None:
            verts = verts * self._check("scale", scale, B, 1)[:, :, None]
        if transl is not None:
            verts = verts + self._check("transl", transl, B, 3)[:, None, :]
        return verts

    def landmarks(self, vertices: torch.Tensor) -> torch.Tensor:
        """(B, 68, 3) iBUG-68 landmarks: barycentric interpolation on faces ``lmk_faces_idx``."""
        if vertices.ndim != 3 or vertices.shape[1:] != self.v_template.shape:
            raise ValueError(f"head/lbs.py HeadLayer.landmarks: vertices must be (B, {self.v_template.shape[0]}, 3), "
                             f"got {tuple(vertices.shape)}")
        tri = vertices[:, self.faces[self.lmk_faces_idx]]  # (B, 68, 3, 3)
        return torch.einsum("lk,blkc->blc", self.lmk_bary_coords, tri)

    def landmarks_subset(self, lmk_vertices: torch.Tensor) -> torch.Tensor:
        """(B, 68, 3) landmarks from ``forward(..., vertex_idx=self.lmk_vertex_idx)`` output (B, N, 3)."""
        tri = lmk_vertices[:, self.lmk_local_faces]  # (B, 68, 3, 3)
        return torch.einsum("lk,blkc->blc", self.lmk_bary_coords, tri)
