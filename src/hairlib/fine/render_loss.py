"""L_render of Stage II: one training view per iteration, strands as camera-facing ribbons through the
soft rasteriser (:mod:`hairlib.render`) with the bust mesh (marching cubes of f_bust) as occluder.

* L_mask = mean |m_hat - m| (soft silhouette against the view's hair mask);
* L_rgb = mean m |I_hat - I| (masked L1), I_hat from the neural renderer
  (:class:`hairlib.render.neural.NeuralHairRenderer`) fed with the soft-rasterised appearance
  descriptors (multiplied by the silhouette, as the official shader does) and the hard-rasterised
  projected orientations.

``render_mode = "hard"`` (method ``render_ns``, the Neural Strands render loss) rasterises with a
z-buffer instead: the descriptors of the nearest face only, gradients through the features and
barycentrics of that face, and a 0/1 coverage without gradients.

Strands arrive in metres and are converted to scene units for the cameras (``1 / scene_to_metres``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

from .config import FineConfig


def _resize(img: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    import cv2

    if img.shape[:2] == size:
        return img
    return cv2.resize(img, (size[1], size[0]), interpolation=cv2.INTER_AREA)


class RenderLoss:
    """Callable (step, strands (N, L, 3) metres, z_app (N, C)) -> {"silhouette", "rgb"} (scalars).

    Args:
        cams: CameraBatch of the training views (scene units).
        images: (V, H, W, 3) float32 in [0, 1]; masks: (V, H, W) hair masks in [0, 1].
        occluder: (verts (B, 3) scene units, faces (F, 3)) of the bust, or None.
        renderer: the neural renderer (trainable; optimised with the texture).
        to_scene: metres -> scene units factor.
    """

    def __init__(self, cams, images: torch.Tensor, masks: torch.Tensor, occluder, renderer: nn.Module | None,
                 cfg: FineConfig, to_scene: float, seed: int = 0) -> None:
        self.cams, self.images, self.masks, self.occluder = cams, images, masks, occluder
        self.renderer, self.cfg, self.to_scene = renderer, cfg, float(to_scene)
        self.order = torch.randperm(len(images), generator=torch.Generator().manual_seed(seed))
        self._occluder_depth: dict[int, torch.Tensor] = {}

    def occluder_depth(self, v: int, cam, size: tuple[int, int]) -> torch.Tensor | None:
        """(H, W) depth map of the bust in view ``v``, rasterised once per view: the bust and the
        cameras do not change during a fit (:func:`hairlib.render.raster.occluder_depth_map`)."""
        from hairlib.render.raster import occluder_depth_map

        if self.occluder is None:
            return None
        if v not in self._occluder_depth:
            self._occluder_depth[v] = occluder_depth_map(self.occluder[0], self.occluder[1], cam, size)
        return self._occluder_depth[v]

    def view(self, step: int) -> int:
        """The training view of iteration ``step`` (a seeded cycle over all views: resumable)."""
        return int(self.order[step % len(self.order)])

    def render(self, step: int, strands: torch.Tensor, z_app: torch.Tensor) -> dict[str, torch.Tensor]:
        from hairlib.render.quads import strand_quads
        from hairlib.render.raster import camera_for_size, hard_rasterize
        from hairlib.render.strands import render_orientations, render_strands

        n = min(self.cfg.render_strands, len(strands))
        pick = torch.randperm(len(strands), generator=torch.Generator().manual_seed(self.cfg.seed * 100_003 + step))[:n]
        pick = pick.to(strands.device)
        s = strands[pick] * self.to_scene
        za = z_app[pick]
        v = self.view(step)
        H, W = self.images.shape[1:3]
        cam = camera_for_size(self.cams[v:v + 1], (H, W))
        half = 0.5 * self.cfg.strand_width * self.to_scene
        depth = self.occluder_depth(v, cam, (H, W))
        occ = {} if depth is None else {"occluder": depth}
        if self.cfg.render_mode == "soft":
            out = render_strands(s, cam, (H, W), half, za, faces_per_pixel=16, blur_radius=1e-4, sigma=1e-5,
                                 gamma=1e-5, **occ)
            sil, app = out.silhouette, out.features * out.silhouette[..., None]
        else:
            verts, faces, face_strand, _ = strand_quads(s, cam, half)
            kw = {} if depth is None else {"occluder_depth": depth}
            out = hard_rasterize(verts, faces, cam, (H, W), features=za[face_strand], features_on="face", **kw)
            sil, app = out.silhouette, out.features
        result = {"silhouette": sil, "appearance": app}
        if self.renderer is not None:
            with torch.no_grad():
                orient = render_orientations(s.detach(), cam, (H, W), half, **occ).channels
            rgb = self.renderer(app.permute(2, 0, 1)[None], orient.permute(2, 0, 1)[None].to(app))[0].permute(1, 2, 0)
            result["rgb"] = rgb
        return result

    def __call__(self, step: int, strands: torch.Tensor, z_app: torch.Tensor) -> dict[str, torch.Tensor]:
        r = self.render(step, strands, z_app)
        v = self.view(step)
        m = self.masks[v].to(r["silhouette"])
        out = {"silhouette": (r["silhouette"] - m).abs().mean()}
        if "rgb" in r:
            out["rgb"] = masked_l1(r["rgb"], self.images[v].to(r["rgb"]), m)
        return out


def masked_l1(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """L_rgb as the official code normalises it: sum over pixels and channels of |pred - target| x mask,
    divided by the mask's sum (+ 1e-5), i.e. the per-hair-pixel L1 summed over the channels.

    A mean over every pixel and channel, as this module took before, is 3 HW / sum(mask) times smaller:
    10x and 12.6x on our straight and curly subjects, whose hair covers 30 % and 24 % of a view.

    Args:
        pred, target: (H, W, C) colours in [0, 1].
        mask: (H, W) hair mask in [0, 1].
    Returns:
        scalar tensor.
    """
    if pred.shape != target.shape or pred.shape[:2] != mask.shape:
        raise ValueError(f"hairlib.fine.render_loss: pred {tuple(pred.shape)}, target {tuple(target.shape)} and "
                         f"mask {tuple(mask.shape)} do not match")
    return ((pred - target).abs() * mask[..., None]).sum() / (mask.sum() + 1e-5)


def hair_mask_dir(cfg: FineConfig, masks_dir: str | Path | None, coarse_dir: str | Path) -> tuple[Path, str]:
    """The folder of the render loss's hair masks for ``cfg.mask_source`` and who writes it.

    Returns:
        (``masks_dir/hair`` or ``coarse_dir/masks_refined/hair``, a hint naming the writer).
    """
    if cfg.mask_source == "refined":
        return (Path(coarse_dir) / "masks_refined" / "hair",
                "rule coarse writes results/{subject}/coarse/masks_refined/ with coarse.write_refined_masks: true")
    if cfg.mask_source != "input":
        raise ValueError(f"config key 'fine.mask_source': {cfg.mask_source!r} is not 'input' or 'refined'")
    if masks_dir is None:
        raise ValueError("fine: the render loss needs results/{subject}/masks (masks_dir) with mask_source 'input'")
    return Path(masks_dir) / "hair", "rule masks writes results/{subject}/masks/hair/"


#: added to ``cfg.seed`` (times a prime) to seed the neural renderer's initial weights
RENDERER_SEED_OFFSET = 7


def build_render_loss(scene, masks_dir: str | Path | None, coarse_dir: str | Path, cfg: FineConfig,
                      scene_to_metres: float, device) -> tuple[RenderLoss, list[nn.Module]]:
    """The render loss of a subject: its images and hair masks at ``cfg.render_resolution`` (longest
    side), the bust mesh ``coarse/bust.ply`` (metres) as occluder, and a fresh neural renderer when
    L_rgb is on. The hair masks are ``masks_dir/hair/NNN.png`` (``cfg.mask_source = "input"``) or
    Stage I's ``coarse_dir/masks_refined/hair/NNN.png`` ("refined"), one per view of ``scene``.
    Returns (loss, trainable modules).

    Raises:
        ValueError: naming the mask file of a view that has none, or the missing bust mesh.
    """
    import trimesh

    from hairlib.geometry.cameras import CameraBatch
    from hairlib.io.images import read_image, read_mask
    from hairlib.render.neural import NeuralHairRenderer

    hair_dir, writer = hair_mask_dir(cfg, masks_dir, coarse_dir)
    h0, w0 = scene.cameras[0].height, scene.cameras[0].width
    s = cfg.render_resolution / max(h0, w0)
    size = (max(1, round(h0 * s)), max(1, round(w0 * s)))
    imgs, masks = [], []
    for name, path in zip(scene.names, scene.image_paths):
        mp = hair_dir / f"{name}.png"
        if not mp.is_file():
            raise ValueError(f"{mp}: missing hair mask of view {name} (fine.mask_source {cfg.mask_source!r}; {writer})")
        imgs.append(_resize(read_image(path).astype(np.float32) / 255.0, size))
        masks.append(_resize(np.asarray(read_mask(mp), np.float32), size))
    cams = CameraBatch.from_cameras(scene.cameras, device)
    bust = Path(coarse_dir) / "bust.ply"
    occ = None
    if bust.is_file():
        mesh = trimesh.load(bust, process=False)
        occ = (torch.as_tensor(np.asarray(mesh.vertices) / scene_to_metres, dtype=torch.float32, device=device),
               torch.as_tensor(np.asarray(mesh.faces), dtype=torch.int64, device=device))
    else:
        raise ValueError(f"{bust}: missing bust mesh (the render loss's occluder)")
    renderer = None
    if cfg.losses.rgb:
        # initialised from cfg.seed, not from the process's global RNG: torch seeds that afresh in
        # every process, so an unseeded renderer made each rerun of the same config another fit
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg.seed * 1_000_003 + RENDERER_SEED_OFFSET)
            renderer = NeuralHairRenderer(cfg.appearance_channels, 4, 3)
        renderer = renderer.to(device)
    loss = RenderLoss(cams, torch.as_tensor(np.stack(imgs), device=device), torch.as_tensor(np.stack(masks), device=device),
                      occ, renderer, cfg, 1.0 / scene_to_metres, cfg.seed)
    return loss, ([renderer] if renderer is not None else [])
