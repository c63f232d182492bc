"""A synthetic orbit "phone video" of a synthetic subject, with texture for SIFT and known cameras.

The multi-view renderer (:mod:`hairlib.synth.render`) shows the bust in skin colour on a plain
grey background: structure from motion finds almost no features there (~300 keypoints, an empty
reconstruction). For the video path (issue #4) this module builds its own Mitsuba scene, reusing
the renderer's helpers (sensor mapping, curve file, hair BSDF, lights, sRGB encoding):

* the bust carries a "dead leaves" texture (sharp-edged discs at all scales, see
  :func:`noise_texture`): UVs are a cylindrical projection about the world +y axis through the
  head centre, u = azimuth / 2 pi, v = height;
* a textured backdrop surrounds the subject: an inward-facing open cylinder about +y of mean
  radius ``backdrop_radius`` (metres), folded (radius x (1 + 0.12 sin 7 phi)) so that no view
  sees a single plane, with ONE tile of texture round it (a repeated texture made false matches
  120 deg apart and a broken model, measured), plus a textured floor disc;
* bust, backdrop and floor are textured *area emitters* (black BSDF): their colour is
  view-independent and noise-free at 2 spp, so SIFT matches are stable across the orbit and a
  frame costs ~0.3 s (320x240, one free core); the hair is Mitsuba's ``hair`` BSDF lit by the
  renderer's key and fill point lights (moved inside the backdrop) and by the emitters.
  This is a test video for structure from motion, not a photoreal render.

The camera orbits the head centre at head height (elevation ``elevation_deg``) at distance
``orbit_radius`` over ``arc_deg`` degrees of azimuth (world frame of the synthetic subjects: +y up,
azimuth measured about +y from +z, see :mod:`hairlib.geometry.rigs`). The angular speed varies
along the video (``speed_variation``: azimuth(s) = arc (s + a sin(2 pi s) / (2 pi)), s = t / T)
like a hand-held orbit, so frames evenly spaced in time are *not* evenly spaced in angle.
Frames listed in ``blurred`` get a horizontal motion-blur kernel of ``blur_px`` pixels
(cv2.filter2D), standing in for camera shake.

Outputs of :func:`render_orbit_video` (``out_dir``)::

    frames/NNNNN.png     every frame, sRGB (H, W, 3)
    video.mp4            the same frames, cv2.VideoWriter 'mp4v' at ``fps``
    masks/NNNNN.png      person silhouette (hair + bust coverage), [0, 1]
    masks_hair/NNNNN.png hair coverage, [0, 1]
    truth.npz            K (3, 3), R (N, 3, 3), t (N, 3) OpenCV, metres; azimuth_deg (N,);
                         blurred (k,) frame indices; head_center (3,), head_radius, orbit_radius;
                         landmarks3d (68, 3) metres (the template head at rest, as rendered)
    gt/head.npz          vertices (V, 3), landmarks3d (68, 3), betas (S,) of the rendered bust, metres
    gt/bust.obj          the rendered bust mesh, metres
    gt/strands.hair      the rendered hairstyle, metres (when num_strands > 0)

Everything is in the true world frame in metres; a video scene built from these frames by
:func:`hairlib.preprocess.normalise.build_video_scene` is in SfM units, and its ``truth_dir``
option maps this ground truth into the SfM frame by the Sim(3) between the SfM and the true
camera centres (so the ``synthetic`` landmark backend works on the video scene, and the true
``sfm_to_metres`` factor is known).
"""

from __future__ import annotations

import json
import logging
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np

from hairlib.io.images import write_image, write_mask
from hairlib.io.scene_types import Camera
from hairlib.geometry.rigs import intrinsics, look_at_rig
from hairlib.synth.render import (
    _channels,
    _hair_bsdf,
    _lights,
    _mitsuba,
    _pick,
    default_strand_radius,
    sensor_dict,
    srgb_encode,
    write_curve_file,
)

log = logging.getLogger("hairlib.synth")

FRAMES_DIR = "frames"
MASKS_DIR = "masks"
HAIR_MASKS_DIR = "masks_hair"
GT_DIR = "gt"
VIDEO_FILE = "video.mp4"
TRUTH_FILE = "truth.npz"
CONFIG_FILE = "config.json"
WALL_WAVE = 0.12
INTEGRATOR = {"type": "direct", "emitter_samples": 1, "bsdf_samples": 1}


@dataclass
class OrbitVideoConfig:
    """Everything that defines a synthetic orbit video (deterministic for ``seed``).

    Attributes:
        num_frames: frames in the video, >= 2.
        width, height: frame size in pixels (any aspect ratio), each in [64, 2048].
        fov_deg: horizontal field of view, degrees.
        orbit_radius: camera distance to the head centre, metres.
        elevation_deg: camera elevation above the head centre, degrees.
        arc_deg: azimuth range covered by the video, degrees (360: a closed orbit; the last
            frame stops one step short of the first).
        speed_variation: a in azimuth(s) = arc (s + a sin(2 pi s) / (2 pi)); |a| < 1.
        blurred: frame indices that get motion blur.
        blur_px: motion-blur kernel length, pixels (odd, >= 3).
        num_strands, style, length: the hairstyle (``hairlib.synth.hairstyle``).
        spp: samples per pixel of the shaded pass.
        backdrop_radius: radius of the textured backdrop cylinder, metres (> orbit_radius).
        fps: frame rate written to the mp4 and used for the time stamps.
        seed: subject, texture and sampler seed.
    """

    num_frames: int = 36
    width: int = 320
    height: int = 240
    fov_deg: float = 45.0
    orbit_radius: float = 0.75
    elevation_deg: float = 5.0
    arc_deg: float = 240.0
    speed_variation: float = 0.4
    blurred: tuple[int, ...] = (5, 12, 20, 29)
    blur_px: int = 11
    num_strands: int = 1500
    style: str = "straight"
    length: str = "medium"
    spp: int = 2
    backdrop_radius: float = 1.3
    fps: float = 10.0
    seed: int = 0

    def validate(self) -> None:
        """Raise ValueError naming the field when a value is out of range."""
        def bad(key: str, msg: str) -> ValueError:
            return ValueError(f"synth/video.py OrbitVideoConfig: key '{key}': {msg}")

        if not isinstance(self.num_frames, int) or self.num_frames < 2:
            raise bad("num_frames", f"must be an integer >= 2, got {self.num_frames!r}")
        for key in ("width", "height"):
            v = getattr(self, key)
            if not isinstance(v, int) or not 64 <= v <= 2048:
                raise bad(key, f"must be an integer in [64, 2048] px, got {v!r}")
        if not 5.0 < self.fov_deg < 120.0:
            raise bad("fov_deg", f"must be in (5, 120) degrees, got {self.fov_deg!r}")
        wall = self.backdrop_radius * (1.0 - WALL_WAVE)  # nearest point of the folded wall
        if not 0.3 < self.orbit_radius < wall - 0.1:
            raise bad("orbit_radius", f"must be in (0.3, {wall - 0.1:.2f}) m (the backdrop's nearest fold is at "
                      f"{wall:.2f} m), got {self.orbit_radius!r}")
        if not 0.0 < self.arc_deg <= 360.0:
            raise bad("arc_deg", f"must be in (0, 360], got {self.arc_deg!r}")
        if not abs(self.speed_variation) < 1.0:
            raise bad("speed_variation", f"must be in (-1, 1), got {self.speed_variation!r}")
        if any(not 0 <= int(i) < self.num_frames for i in self.blurred):
            raise bad("blurred", f"frame indices must be in [0, {self.num_frames}), got {self.blurred!r}")
        if self.blur_px < 3:
            raise bad("blur_px", f"must be >= 3 pixels, got {self.blur_px!r}")
        if self.spp < 1 or self.num_strands < 0 or self.fps <= 0:
            raise bad("spp/num_strands/fps", f"need spp >= 1, num_strands >= 0, fps > 0, got {self.spp}, "
                      f"{self.num_strands}, {self.fps}")


@dataclass
class OrbitVideo:
    """A rendered orbit video (see the module docstring for the files).

    Attributes:
        root: output folder; frames_dir: the PNG frames; video_path: the mp4 (None if the
        OpenCV build cannot write mp4v); cameras: true OpenCV cameras per frame (metres);
        azimuth_deg: (N,) true azimuth per frame; blurred: indices of blurred frames;
        head_center: (3,) metres; head_radius: metres; masks_dir: person silhouettes;
        hair_masks_dir: hair coverage (None for a folder rendered before it existed).
    """

    root: Path
    frames_dir: Path
    video_path: Path | None
    masks_dir: Path
    cameras: list[Camera]
    azimuth_deg: np.ndarray
    blurred: tuple[int, ...]
    head_center: np.ndarray
    head_radius: float
    config: OrbitVideoConfig = field(default_factory=OrbitVideoConfig)
    hair_masks_dir: Path | None = None

    @property
    def orbit_radius(self) -> float:
        return float(self.config.orbit_radius)


def orbit_azimuths(cfg: OrbitVideoConfig) -> np.ndarray:
    """(N,) azimuth in degrees of each frame: arc (s + a sin(2 pi s) / (2 pi)), s = i / N (closed
    orbit) or i / (N - 1) (open arc)."""
    n = cfg.num_frames
    s = np.arange(n) / (n if cfg.arc_deg >= 360.0 else n - 1)
    return cfg.arc_deg * (s + cfg.speed_variation * np.sin(2 * np.pi * s) / (2 * np.pi))


def orbit_cameras(cfg: OrbitVideoConfig, center: np.ndarray) -> list[Camera]:
    """True OpenCV cameras of the orbit around ``center`` (3,) metres, world +y up."""
    K = intrinsics(cfg.width, cfg.height, cfg.fov_deg)
    return look_at_rig([(float(az), cfg.elevation_deg) for az in orbit_azimuths(cfg)], center, cfg.orbit_radius, K,
                       cfg.width, cfg.height)


def noise_texture(size: tuple[int, int], rng: np.random.Generator, *, base: tuple[float, float, float],
                  contrast: float = 0.8, r_min: float = 3.0, r_max: float = 40.0) -> np.ndarray:
    """(H, W, 3) float32 linear-RGB "dead leaves" texture around colour ``base``.

    Overlapping discs with radii ~ r^-3 between ``r_min`` and ``r_max`` texels, each a random
    brightness exp(contrast * N(0, 1)) times a random tint of ``base``: sharp-edged blobs at
    every scale, which is what SIFT needs (a smooth noise gives ~1300 keypoints per frame and
    breaks the orbit into several models; measured).
    """
    h, w = size
    img = np.empty((h, w, 3), np.float32)
    img[:] = np.asarray(base, np.float32)
    n = int(4.0 * h * w / (np.pi * r_min * r_max))
    u = rng.uniform(size=n)
    radii = 1.0 / np.sqrt((1 - u) / r_min**2 + u / r_max**2)  # pdf ~ r^-3 on [r_min, r_max]
    xs, ys = rng.uniform(0, w, n), rng.uniform(0, h, n)
    gains = np.exp(contrast * rng.standard_normal(n))[:, None] * rng.uniform(0.7, 1.3, (n, 3))
    for x, y, r, g in zip(xs, ys, radii, gains):
        col = tuple(float(c) for c in np.asarray(base) * g)
        cv2.circle(img, (int(x), int(y)), int(round(r)), col, thickness=-1, lineType=cv2.LINE_AA)
    return np.clip(img, 0.005, 0.95).astype(np.float32)


def _cylinder_mesh(mi, name: str, radius: float, y0: float, y1: float, inward: bool, n: int = 420):
    """Open folded cylinder about +y (x = r sin(phi), z = r cos(phi), r = radius (1 + WALL_WAVE
    sin(7 phi))) with UVs (phi / 2 pi, height)."""
    phi = np.linspace(0.0, 2 * np.pi, n + 1)
    r = radius * (1.0 + WALL_WAVE * np.sin(7 * phi))  # folds: not one plane in any view
    ring = np.stack([r * np.sin(phi), np.zeros_like(phi), r * np.cos(phi)], 1)
    v = np.concatenate([ring + [0, y0, 0], ring + [0, y1, 0]])
    uv = np.concatenate([np.stack([phi / (2 * np.pi), np.zeros_like(phi)], 1),
                         np.stack([phi / (2 * np.pi), np.ones_like(phi)], 1)])
    i = np.arange(n)
    a, b, c, d = i, i + 1, i + n + 1, i + n + 2
    f = np.concatenate([np.stack([a, c, b], 1), np.stack([b, c, d], 1)])
    if not inward:  # (a, c, b) winds with the normal pointing to the axis
        f = f[:, ::-1]
    return _mesh(mi, name, v, f, uv)  # one tile: a repeated texture makes false matches


def _disc_mesh(mi, name: str, radius: float, y: float, n: int = 64):
    """Horizontal disc at height y facing +y, UVs = planar (x, z) / (2 radius) + 0.5."""
    phi = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    v = np.concatenate([[[0.0, y, 0.0]], np.stack([radius * np.sin(phi), np.full(n, y), radius * np.cos(phi)], 1)])
    f = np.stack([np.zeros(n, int), 1 + np.arange(n), 1 + (np.arange(n) + 1) % n], 1)
    uv = v[:, [0, 2]] / (2 * radius) + 0.5
    return _mesh(mi, name, v, f, uv)


def _mesh(mi, name: str, v: np.ndarray, f: np.ndarray, uv: np.ndarray):
    mesh = mi.Mesh(name, vertex_count=len(v), face_count=len(f), has_vertex_normals=False, has_vertex_texcoords=True)
    params = mi.traverse(mesh)
    params["vertex_positions"] = np.asarray(v, np.float32).ravel().tolist()
    params["faces"] = np.asarray(f, np.uint32).ravel().tolist()
    params["vertex_texcoords"] = np.asarray(uv, np.float32).ravel().tolist()
    params.update()
    return mesh


def _bust_uv(v: np.ndarray, center: np.ndarray) -> np.ndarray:
    """Cylindrical UVs of the bust about +y through ``center``: (azimuth / 2 pi, height in m * 2)."""
    d = v - center
    u = (np.arctan2(d[:, 0], d[:, 2]) / (2 * np.pi)) % 1.0
    return np.stack([u, 0.5 + 2.0 * d[:, 1]], 1)


def _write_texture(path: Path, tex: np.ndarray) -> None:
    write_image(path, srgb_encode(tex))


def render_orbit_video(cfg: OrbitVideoConfig, out_dir: str | Path, *, mp4: bool = True) -> OrbitVideo:
    """Render the orbit video of ``cfg`` into ``out_dir`` (layout in the module docstring).

    Cost: ~0.3 s per 320x240 frame at spp 2 (shaded + label pass) on a free 2-core CPU; 36
    frames took 21 s of CPU (wall 56-125 s on the shared machine).
    """
    from hairlib.head.template import template_head
    from hairlib.io.strandset import StrandSet
    from hairlib.synth.hairstyle import HairstyleParams, generate_hairstyle

    cfg.validate()
    out = Path(out_dir)
    (out / FRAMES_DIR).mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(cfg.seed)
    head = template_head()
    verts = head.shaped_vertices(np.zeros(head.shapedirs.shape[2]))
    faces = np.asarray(head.f, np.int64)
    center = np.asarray(head.meta["head_center"], np.float64).reshape(3)
    radius = float(head.meta["head_radius"])
    if cfg.num_strands > 0:
        strands = generate_hairstyle(head, HairstyleParams(style=cfg.style, length=cfg.length,
                                                           num_strands=int(cfg.num_strands), parting="none",
                                                           seed=int(cfg.seed)), vertices=verts)
    else:
        strands = StrandSet.from_array(np.zeros((0, 2, 3), np.float32))
    cams = orbit_cameras(cfg, center)
    mi = _mitsuba()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="hairlib_video_") as tmp:
        tmp = Path(tmp)
        _write_texture(tmp / "bust.png", noise_texture((512, 1024), rng, base=(0.5, 0.35, 0.28), contrast=0.8,
                                                       r_min=3.0, r_max=30.0))
        _write_texture(tmp / "wall.png", noise_texture((512, 4096), rng, base=(0.15, 0.15, 0.15), contrast=1.1,
                                                       r_min=4.0, r_max=40.0))
        _write_texture(tmp / "floor.png", noise_texture((512, 512), rng, base=(0.12, 0.11, 0.10), contrast=1.1,
                                                        r_min=4.0, r_max=30.0))
        bust = _mesh(mi, "bust", verts, faces, _bust_uv(verts, center))
        wall = _cylinder_mesh(mi, "wall", cfg.backdrop_radius, verts[:, 1].min() - 0.3, center[1] + 1.2, inward=True)
        floor = _disc_mesh(mi, "floor", cfg.backdrop_radius * (1 + WALL_WAVE), verts[:, 1].min() - 0.3)
        strand_r = default_strand_radius(strands, cams)
        n_curves = write_curve_file(tmp / "hair.txt", strands, strand_r) if strands.num_strands else 0

        def emit(name: str) -> dict:  # textured area light: view-independent, needs no lighting
            return {"type": "area", "radiance": {"type": "bitmap", "filename": str(tmp / name),
                                                 "filter_type": "bilinear", "raw": False}}

        def flat(rgb) -> dict:
            return {"type": "diffuse", "reflectance": {"type": "rgb", "value": list(rgb)}}

        def scene(integrator: dict, bsdfs: dict, lights: dict):
            d = {"type": "scene", "integrator": integrator}
            for key, shape in (("bust", bust), ("wall", wall), ("floor", floor)):
                material = bsdfs[key]
                shape_d = {"type": "ply", "filename": str(tmp / f"{key}.ply")}
                if material["type"] == "area":
                    shape_d["emitter"] = material
                    shape_d["bsdf"] = flat((0, 0, 0))
                else:
                    shape_d["bsdf"] = {"type": "twosided", "bsdf": material}
                shape.write_ply(str(tmp / f"{key}.ply"))
                d[key] = shape_d
            if n_curves:
                d["hair"] = {"type": "linearcurve", "filename": str(tmp / "hair.txt"), "bsdf": bsdfs["hair"]}
            d.update(lights)
            return mi.load_dict(d)

        lights = _lights(center, radius)
        del lights["env"]  # the emissive backdrop is the ambient light
        for key in ("key", "fill"):  # keep the point lights well inside the backdrop
            p = np.asarray(lights[key]["position"]) - center
            lights[key]["position"] = (center + 0.5 * cfg.backdrop_radius * p / np.linalg.norm(p)).tolist()
            lights[key]["intensity"]["value"] = [lights[key]["sampling_weight"] * (0.5 * cfg.backdrop_radius) ** 2] * 3
        shaded = scene(dict(INTEGRATOR),
                       {"bust": emit("bust.png"), "wall": emit("wall.png"), "floor": emit("floor.png"),
                        "hair": _hair_bsdf("brown")}, lights)
        labels = scene({"type": "aov", "aovs": "alb:albedo"},
                       {"bust": flat((0, 1, 0)), "wall": flat((0, 0, 0)), "floor": flat((0, 0, 0)),
                        "hair": flat((1, 0, 0))}, {})
    log.info("video: scene built in %.1f s (%d curves)", time.perf_counter() - t0, n_curves)
    kernel = np.zeros((cfg.blur_px, cfg.blur_px), np.float32)
    kernel[cfg.blur_px // 2, :] = 1.0 / cfg.blur_px
    blurred = tuple(sorted({int(i) for i in cfg.blurred}))
    frames = []
    for i, cam in enumerate(cams):
        t1 = time.perf_counter()
        s = int(cfg.seed) * 100003 + i
        sensor = mi.load_dict(sensor_dict(cam, spp=int(cfg.spp)))
        rgb = srgb_encode(np.array(mi.render(shaded, sensor=sensor, seed=s), dtype=np.float32)[..., :3])
        if i in blurred:
            rgb = cv2.filter2D(rgb, -1, kernel, borderType=cv2.BORDER_REFLECT)
        lab = mi.load_dict(sensor_dict(cam, spp=2))
        mi.render(labels, sensor=lab, seed=s)
        ch = _channels(lab)
        hair = np.clip(_pick(ch, "alb.R"), 0.0, 1.0)
        person = np.clip(hair + _pick(ch, "alb.G"), 0.0, 1.0)
        write_image(out / FRAMES_DIR / f"{i:05d}.png", rgb)
        write_mask(out / MASKS_DIR / f"{i:05d}.png", person)
        write_mask(out / HAIR_MASKS_DIR / f"{i:05d}.png", hair)
        frames.append(rgb)
        log.debug("video: frame %d/%d in %.2f s", i + 1, len(cams), time.perf_counter() - t1)
    log.info("video: %d frames %dx%d in %.1f s", len(cams), cfg.width, cfg.height, time.perf_counter() - t0)
    video_path = write_mp4(out / VIDEO_FILE, frames, cfg.fps) if mp4 else None
    (out / CONFIG_FILE).write_text(json.dumps(asdict(cfg), indent=2))
    landmarks3d = head.landmarks(verts)
    _write_ground_truth(out / GT_DIR, verts, faces, landmarks3d, np.zeros(head.shapedirs.shape[2]), strands)
    np.savez(out / TRUTH_FILE, K=cams[0].K, R=np.stack([c.R for c in cams]), t=np.stack([c.t for c in cams]),
             azimuth_deg=orbit_azimuths(cfg), blurred=np.asarray(blurred, np.int64), head_center=center,
             head_radius=radius, orbit_radius=cfg.orbit_radius, landmarks3d=landmarks3d)
    return OrbitVideo(out, out / FRAMES_DIR, video_path, out / MASKS_DIR, cams, orbit_azimuths(cfg), blurred,
                      center, radius, cfg, out / HAIR_MASKS_DIR)


def _write_ground_truth(gt: Path, verts: np.ndarray, faces: np.ndarray, landmarks3d: np.ndarray, betas: np.ndarray,
                        strands) -> None:
    """gt/head.npz, gt/bust.obj and gt/strands.hair of the rendered subject (metres, true world frame)."""
    from hairlib.io.meshes import write_mesh
    from hairlib.io.strands import write_strands

    gt.mkdir(parents=True, exist_ok=True)
    np.savez(gt / "head.npz", vertices=np.asarray(verts, np.float64), landmarks3d=np.asarray(landmarks3d, np.float64),
             betas=np.asarray(betas, np.float64))
    write_mesh(gt / "bust.obj", verts, faces)
    if strands.num_strands:
        write_strands(gt / "strands.hair", strands)


def load_orbit_video(root: str | Path) -> OrbitVideo:
    """An orbit video written by :func:`render_orbit_video` (config.json + truth.npz)."""
    root = Path(root)
    if not (root / TRUTH_FILE).is_file() or not (root / CONFIG_FILE).is_file():
        raise ValueError(f"{root}: not an orbit video folder (missing {TRUTH_FILE} or {CONFIG_FILE})")
    raw = json.loads((root / CONFIG_FILE).read_text())
    raw["blurred"] = tuple(raw["blurred"])
    cfg = OrbitVideoConfig(**raw)
    z = np.load(root / TRUTH_FILE)
    cams = [Camera(K=z["K"].copy(), R=R, t=t, width=cfg.width, height=cfg.height) for R, t in zip(z["R"], z["t"])]
    mp4 = root / VIDEO_FILE
    hair = root / HAIR_MASKS_DIR
    return OrbitVideo(root, root / FRAMES_DIR, mp4 if mp4.is_file() else None, root / MASKS_DIR, cams,
                      z["azimuth_deg"], tuple(int(i) for i in z["blurred"]), z["head_center"],
                      float(z["head_radius"]), cfg, hair if hair.is_dir() else None)


def cached_orbit_video(cache_root: str | Path, cfg: OrbitVideoConfig | None = None) -> OrbitVideo:
    """The orbit video of ``cfg`` under ``cache_root``/orbit_<hash>, rendered on first use
    (tests share one render per session this way)."""
    import hashlib

    cfg = cfg or OrbitVideoConfig()
    key = hashlib.sha1(json.dumps(asdict(cfg), sort_keys=True).encode()).hexdigest()[:10]
    root = Path(cache_root) / f"orbit_{key}"
    if (root / TRUTH_FILE).is_file():
        return load_orbit_video(root)
    return render_orbit_video(cfg, root)


def write_mp4(path: str | Path, frames: list[np.ndarray], fps: float) -> Path | None:
    """Write RGB uint8 frames as an mp4 ('mp4v' fourcc); None when this OpenCV cannot encode it."""
    path = Path(path)
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
    if not writer.isOpened():
        log.warning("video: OpenCV cannot write %s with fourcc mp4v; skipped", path)
        return None
    for f in frames:
        writer.write(np.ascontiguousarray(f[:, :, ::-1]))
    writer.release()
    return path
