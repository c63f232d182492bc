"""Multi-view Mitsuba 3 renders of a bust mesh with hair strands, with exact masks and depth.

Two Mitsuba scenes are built ONCE per call and only the sensor changes per view:

* the *shaded* scene: the bust with a skin-like principled BSDF, the hair as a
  ``linearcurve`` shape with Mitsuba's ``hair`` BSDF (eumelanin / pheomelanin), a key point
  light, a dimmer fill light from the other side and a weak constant environment, which is
  also the plain grey background; rendered with the ``path`` integrator -> sRGB uint8;
* the *label* scene: the same geometry with flat diffuse colours (hair (1, 0, 0), bust
  (0, 1, 0)) rendered with the ``aov`` integrator (``albedo`` + ``position``); with the box
  pixel filter used for both passes (so RGB and masks cover the same footprint) the albedo
  channels are the coverage fractions of the front-most surface in each pixel. Mitsuba's
  ``depth`` AOV is the ray distance measured from the near-clip plane, not z; we use the
  ``position`` AOV instead: divided by the coverage it is the mean world position of the hits,
  and since OpenCV z = R[2] . X + t[2] is linear in X, this gives the exact mean z-depth.

Camera mapping: an OpenCV camera (x right, y down, z forward) maps to Mitsuba's camera frame
(which looks along +z with +y up and +x to the image *left*) by flipping x and y:
``to_world = [R^T diag(-1, -1, 1) | C]``. Mitsuba's film pixel i spans [i, i + 1), i.e. its
centre is i + 0.5, while :class:`Camera` puts pixel centres at integers; so the Mitsuba film
centre W / 2 is the OpenCV principal point (W - 1) / 2, and an off-centre principal point maps
to ``principal_point_offset_x = ((W - 1) / 2 - cx) / W`` (Mitsuba's sign, checked by the
marker test; same for y with H); the
horizontal field of view is ``2 atan(W / (2 fx))``. Square pixels (fx == fy) are required.

Strand radius: a real head has ~100k strands of ~40 um radius; our subjects carry ~10k, and
at 256 px a pixel covers ~1 mm at the head, so physical strands would be 0.06 px wide and
the hair would render as a faint haze with near-empty masks. By default each strand is
therefore drawn with radius ``max(physical radius, 0.3 px footprint)`` where the footprint is
that of the farthest view at the depth of the hair's centroid: every strand is then at least
~0.6 px wide in every view, and 10k strands cover the scalp about as densely as 100k real ones.

Per-strand colour and pixel sampling (what the Gabor orientation filters of issue #3 see):
real hair is not one uniform colour, and a photograph integrates each pixel's footprint
without Monte-Carlo noise. (1) ``melanin_jitter``: strand j gets eumelanin and pheomelanin
times m_j = exp(melanin_jitter * z_j), z_j ~ N(0, 1) (seeded); since a Mitsuba BSDF belongs to
a shape, the strands are split by m_j into ``MELANIN_GROUPS`` equal-count ``linearcurve``
shapes, each with its group's geometric-mean multiplier. (2) The RGB pass uses Mitsuba's
stratified ``multijitter`` sampler (spp rounded up to a ``floor(sqrt(spp))`` x ``ceil``
grid, e.g. 32 -> 35): sub-pixel strands make the per-sample radiance vary strongly across a
pixel (coverage, the fibre offset h of the hair lobes), and stratifying the pixel lowers that
noise at no cost. Measured with benchmarks/bench_orientation_synthetic.py (256 px straight
subject, 4 views, paper Gabor settings), the median orientation error against the projected
GT strands went from 21.6 deg (independent sampler, uniform colour, 16 spp) to 19.0 (both
changes, 16 spp) and 12.2 (64 spp); one view at 256 spp (old sampler, uniform colour) reaches 7.5. The gap is
sample noise (the brown hair is dark, mean sRGB ~25, per-pixel noise sd ~12 at 16 spp), so
subjects meant for orientation work want spp >= 64.
"""

from __future__ import annotations

import logging
import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hairlib.io.scene_types import Camera
from hairlib.io.strandset import StrandSet

log = logging.getLogger("hairlib.synth")

PHYSICAL_RADIUS = 40e-6  # metres; a typical human scalp hair has a ~80 um diameter
MIN_WIDTH_PX = 0.6  # minimum rendered strand width, pixels
HAIR_COLORS: dict[str, tuple[float, float]] = {  # (eumelanin, pheomelanin), Mitsuba `hair` BSDF
    "black": (8.0, 0.0),
    "dark_brown": (3.0, 0.3),
    "brown": (1.3, 0.2),
    "auburn": (0.9, 1.3),
    "red": (0.3, 2.5),
    "blonde": (0.3, 0.1),
}
SKIN_COLOR = (0.62, 0.42, 0.33)  # linear RGB base colour of the bust
# Path length of the RGB pass: camera ray, direct light and two indirect bounces. On a 10k-strand
# brown hairstyle at 256 px, max_depth 12 costs 1.35x the CPU of 4 for a 0.1% brighter mean
# (measured); lighter hair loses a little more of its inter-strand multiple scattering.
MAX_DEPTH = 4
BACKGROUND_RADIANCE = 0.12  # constant environment: weak ambient and plain grey background
MELANIN_JITTER = 0.3  # std of log(per-strand melanin multiplier): exp(+-0.3) = x0.74 .. x1.35
MELANIN_GROUPS = 8  # curve shapes (one hair BSDF each) the per-strand multipliers are binned into
RGB_SAMPLERS = ("multijitter", "independent")


@dataclass
class RenderedView:
    """One rendered view.

    Attributes:
        rgb: (H, W, 3) uint8 sRGB image.
        hair_mask: (H, W) float32 in [0, 1], fraction of the pixel where hair is the front-most surface.
        bust_mask: (H, W) float32 in [0, 1], same for the bust; hair_mask + bust_mask <= 1.
        depth: (H, W) float32 OpenCV z-depth (along the camera axis) of the front-most surface,
            metres, averaged over the pixel's samples that hit geometry; inf for background.
    """

    rgb: np.ndarray
    hair_mask: np.ndarray
    bust_mask: np.ndarray
    depth: np.ndarray


def _mitsuba():
    """Import Mitsuba, selecting ``scalar_rgb`` unless some variant is already active."""
    import mitsuba as mi

    if mi.variant() is None:
        mi.set_variant("scalar_rgb")
    return mi


def multijitter_count(spp: int) -> int:
    """Sample count Mitsuba's ``multijitter`` sampler uses for ``spp``: floor(sqrt(spp)) * ceil(spp / floor(sqrt(spp)))."""
    a = max(1, math.isqrt(int(spp)))
    return a * (-(-int(spp) // a))


def sensor_dict(camera: Camera, *, spp: int, sampler: str = "independent") -> dict:
    """Mitsuba ``perspective`` sensor dict reproducing ``camera`` (see the module docstring).

    ``sampler`` is a Mitsuba sampler plugin name ("independent", "multijitter", ...); for
    "multijitter" pass a count :func:`multijitter_count` leaves unchanged to avoid its warning.

    Raises:
        ValueError: non-square pixels, skew, or a non-rotation R.
    """
    K = np.asarray(camera.K, dtype=np.float64)
    R = np.asarray(camera.R, dtype=np.float64)
    C = np.asarray(camera.center, dtype=np.float64)
    W, H = int(camera.width), int(camera.height)
    fx, fy = K[0, 0], K[1, 1]
    if not (fx > 0 and abs(fx - fy) <= 1e-6 * fx and abs(K[0, 1]) <= 1e-9 * fx):
        raise ValueError(f"synth/render.py: camera K must have square pixels and no skew, got fx={fx}, fy={fy}, skew={K[0, 1]}")
    if not (np.allclose(R @ R.T, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0):
        raise ValueError("synth/render.py: camera R must be a rotation (orthonormal, det +1)")
    mi = _mitsuba()
    M = np.eye(4)
    M[:3, :3] = R.T @ np.diag([-1.0, -1.0, 1.0])
    M[:3, 3] = C
    film = {"type": "hdrfilm", "width": W, "height": H, "pixel_format": "rgb", "component_format": "float32",
            "rfilter": {"type": "box"}}
    return {
        "type": "perspective",
        "fov": math.degrees(2.0 * math.atan(0.5 * W / fx)),
        "fov_axis": "x",
        "principal_point_offset_x": float(((W - 1) / 2.0 - K[0, 2]) / W),
        "principal_point_offset_y": float(((H - 1) / 2.0 - K[1, 2]) / H),
        "near_clip": 1e-3,
        "far_clip": 1e4,
        "to_world": mi.ScalarTransform4f(M.tolist()),
        "film": film,
        "sampler": {"type": str(sampler), "sample_count": int(spp)},
    }


def default_strand_radius(strands: StrandSet, cameras: list[Camera]) -> float:
    """Render radius in metres: max(PHYSICAL_RADIUS, MIN_WIDTH_PX / 2 pixel footprints).

    The footprint (metres per pixel) is z / fx at the z-depth of the hair centroid, taken in
    the view where it is largest, so strands are >= MIN_WIDTH_PX wide in every view.
    """
    if strands.num_strands == 0 or not cameras:
        return PHYSICAL_RADIUS
    centroid = strands.points.astype(np.float64).mean(axis=0)
    foot = max(float(c.project(centroid)[1]) / float(c.K[0, 0]) for c in cameras)
    return max(PHYSICAL_RADIUS, 0.5 * MIN_WIDTH_PX * foot)


def write_curve_file(path: Path, strands: StrandSet, radius: np.ndarray | float) -> int:
    """Write Mitsuba's curve text format: ``x y z radius`` per line, blank line between strands.

    Strands of fewer than 2 points cannot be curves and are skipped.

    Args:
        path: output file.
        strands: the strands, metres.
        radius: scalar or (P,) per-point radius, metres.
    Returns:
        number of strands written.
    """
    pts = strands.points.astype(np.float64)
    rad = np.broadcast_to(np.asarray(radius, dtype=np.float64), (len(pts),))
    data = np.concatenate([pts, rad[:, None]], axis=1)
    templates: dict[int, str] = {}
    chunks, written = [], 0
    for o, n in zip(strands.offsets.tolist(), strands.counts.tolist()):
        if n < 2:
            continue
        fmt = templates.get(n) or templates.setdefault(n, "%.7g %.7g %.7g %.6g\n" * n + "\n")
        chunks.append(fmt % tuple(data[o : o + n].ravel().tolist()))
        written += 1
    Path(path).write_text("".join(chunks))
    return written


def _validate(bust_vertices: np.ndarray, bust_faces: np.ndarray, strands: StrandSet, cameras: list[Camera]) -> tuple[np.ndarray, np.ndarray]:
    v = np.asarray(bust_vertices, dtype=np.float64)
    f = np.asarray(bust_faces)
    if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
        raise ValueError(f"synth/render.py render_views: bust_vertices must be finite (V, 3), got shape {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0 or not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"synth/render.py render_views: bust_faces must be a non-empty integer (F, 3) array, got {f.shape} {f.dtype}")
    if f.min() < 0 or f.max() >= len(v):
        raise ValueError(f"synth/render.py render_views: bust_faces index outside [0, {len(v)})")
    if not isinstance(strands, StrandSet):
        raise ValueError(f"synth/render.py render_views: strands must be a StrandSet, got {type(strands).__name__}")
    if strands.num_strands and not np.all(np.isfinite(strands.points)):
        raise ValueError("synth/render.py render_views: strand points are not finite")
    if not cameras or not all(isinstance(c, Camera) for c in cameras):
        raise ValueError("synth/render.py render_views: cameras must be a non-empty list of Camera")
    return v, f.astype(np.int64)


def _hair_bsdf(hair_color: str | tuple, scale: float = 1.0) -> dict:
    """Mitsuba ``hair`` BSDF of a colour name or (eumelanin, pheomelanin), both times ``scale``."""
    if isinstance(hair_color, str):
        if hair_color not in HAIR_COLORS:
            raise ValueError(f"synth/render.py: unknown hair_color {hair_color!r}; use one of {sorted(HAIR_COLORS)} or (eumelanin, pheomelanin)")
        eu, pheo = HAIR_COLORS[hair_color]
    else:
        vals = tuple(float(x) for x in hair_color)
        if len(vals) != 2 or min(vals) < 0 or not all(map(math.isfinite, vals)):
            raise ValueError(f"synth/render.py: hair_color tuple must be (eumelanin, pheomelanin) >= 0, got {hair_color!r}")
        eu, pheo = vals
    return {"type": "hair", "eumelanin": eu * float(scale), "pheomelanin": pheo * float(scale)}


def melanin_groups(num_strands: int, jitter: float, seed: int, groups: int = MELANIN_GROUPS) -> tuple[np.ndarray, np.ndarray]:
    """Per-strand melanin multipliers binned into shapes (module docstring, point 1).

    Args:
        num_strands: N.
        jitter: std of log m_j (0: every strand in group 0 with multiplier 1).
        seed: the render seed (the multipliers are deterministic for it).
        groups: number of equal-count groups.
    Returns:
        group: (N,) int64 group of each strand, in [0, G); scale: (G,) float64 geometric-mean
        multiplier of each group (G = 1 when jitter is 0 or N < groups).
    """
    if not (math.isfinite(jitter) and jitter >= 0):
        raise ValueError(f"synth/render.py: melanin_jitter must be finite and >= 0, got {jitter!r}")
    if jitter == 0 or num_strands < groups:
        return np.zeros(num_strands, np.int64), np.ones(1)
    z = np.random.default_rng([int(seed), 0x6D656C]).standard_normal(num_strands)
    group = np.empty(num_strands, np.int64)
    group[np.argsort(z, kind="stable")] = np.arange(num_strands) * groups // num_strands
    scale = np.exp(jitter * np.bincount(group, z, groups) / np.bincount(group, minlength=groups))
    return group, scale


def _lights(center: np.ndarray, radius: float) -> dict:
    """Key light upper front right, fill (1/4 irradiance) from the back left, weak ambient.

    Each emitter's ``sampling_weight`` is its irradiance at the subject (pi L for the
    environment), so next-event estimation picks lights in proportion to what they add: this
    halves the per-pixel noise on the skin at 16 spp against uniform emitter picking (measured).
    """
    out = {}
    for name, direction, irradiance in (("key", (0.55, 0.6, 0.6), 3.2), ("fill", (-0.75, 0.15, -0.45), 0.8)):
        d = np.asarray(direction) / np.linalg.norm(direction)
        dist = 8.0 * radius
        out[name] = {
            "type": "point",
            "position": (center + dist * d).tolist(),
            "intensity": {"type": "rgb", "value": [irradiance * dist**2] * 3},  # E = I / d^2 at the subject
            "sampling_weight": irradiance,
        }
    out["env"] = {"type": "constant", "radiance": {"type": "rgb", "value": [BACKGROUND_RADIANCE] * 3},
                  "sampling_weight": math.pi * BACKGROUND_RADIANCE}
    return out


def _build_scenes(v, f, strands, radius, hair_color, tmp: Path, max_depth: int = MAX_DEPTH,
                  melanin_jitter: float = 0.0, seed: int = 0):
    """(shaded scene, label scene, curves written) sharing the bust PLY and the curve files
    (one per melanin group) in ``tmp``."""
    mi = _mitsuba()
    mesh = mi.Mesh("bust", vertex_count=len(v), face_count=len(f), has_vertex_normals=True)
    params = mi.traverse(mesh)
    params["vertex_positions"] = v.astype(np.float32).ravel().tolist()
    params["faces"] = f.astype(np.uint32).ravel().tolist()
    params.update()
    mesh.recompute_vertex_normals()
    ply = tmp / "bust.ply"
    mesh.write_ply(str(ply))
    group, scale = melanin_groups(strands.num_strands, melanin_jitter, seed)
    rad = np.broadcast_to(np.asarray(radius, dtype=np.float64), (len(strands.points),))
    curves, n_written = [], 0  # (file, melanin scale) per non-empty group
    for g in range(len(scale)) if strands.num_strands else ():
        idx = np.flatnonzero(group == g)
        sub = strands.subset(idx) if len(scale) > 1 else strands
        sub_rad = rad[np.repeat(group == g, strands.counts)] if len(scale) > 1 else rad
        path = tmp / f"hair{g}.txt"
        n = write_curve_file(path, sub, sub_rad)
        if n:
            curves.append((path, float(scale[g])))
            n_written += n

    flat = lambda rgb: {"type": "diffuse", "reflectance": {"type": "rgb", "value": list(rgb)}}  # noqa: E731
    skin = {"type": "principled", "base_color": {"type": "rgb", "value": list(SKIN_COLOR)}, "roughness": 0.55, "specular": 0.35}
    pts = np.concatenate([v, strands.points.astype(np.float64)]) if strands.num_strands else v
    center = 0.5 * (pts.min(0) + pts.max(0))
    size = 0.5 * float(np.linalg.norm(pts.max(0) - pts.min(0)))

    def scene(integrator: dict, bust_bsdf: dict, hair_bsdf, lights: dict) -> object:
        d = {"type": "scene", "integrator": integrator, "bust": {"type": "ply", "filename": str(ply), "bsdf": bust_bsdf}}
        for g, (path, sc) in enumerate(curves):
            d[f"hair{g}"] = {"type": "linearcurve", "filename": str(path), "bsdf": hair_bsdf(sc)}
        d.update(lights)
        return mi.load_dict(d)

    shaded = scene({"type": "path", "max_depth": int(max_depth)}, skin, lambda sc: _hair_bsdf(hair_color, sc),
                   _lights(center, size))
    labels = scene({"type": "aov", "aovs": "pos:position,alb:albedo"}, flat((0, 1, 0)), lambda sc: flat((1, 0, 0)), {})
    return shaded, labels, n_written


def _channels(sensor) -> dict[str, np.ndarray]:
    """Channels of the film developed by the last render, by Mitsuba's own names ("alb.R", "pos.Z", ...)."""
    bmp = sensor.film().bitmap(raw=False)
    names = [f.name for f in bmp.struct_()]
    a = np.array(bmp, dtype=np.float32).reshape(bmp.height(), bmp.width(), len(names))
    return {n: a[..., k] for k, n in enumerate(names)}


def _pick(ch: dict[str, np.ndarray], *names: str) -> np.ndarray:
    for n in names:
        if n in ch:
            return ch[n]
    raise RuntimeError(f"synth/render.py: Mitsuba film has no channel among {names}; got {sorted(ch)}")


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """Linear RGB -> (..., 3) uint8 sRGB (clipped)."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    y = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.round(255.0 * y).astype(np.uint8)


def render_views(
    bust_vertices: np.ndarray,
    bust_faces: np.ndarray,
    strands: StrandSet,
    cameras: list[Camera],
    *,
    spp: int = 16,
    mask_spp: int = 8,
    strand_radius: float | None = None,
    hair_color: str | tuple = "brown",
    seed: int = 0,
    max_depth: int = MAX_DEPTH,
    melanin_jitter: float = MELANIN_JITTER,
    sampler: str = "multijitter",
) -> list[RenderedView]:
    """Render RGB, hair / bust coverage masks and z-depth for every camera.

    Args:
        bust_vertices: (V, 3) bust mesh vertices, world, metres.
        bust_faces: (F, 3) integer triangle indices.
        strands: hair polylines, world, metres (may be empty: bust only).
        cameras: OpenCV cameras (square pixels; any principal point).
        spp: samples per pixel of the shaded (RGB) pass (``multijitter`` rounds it up to
            :func:`multijitter_count`).
        mask_spp: samples per pixel of the label pass (masks quantised to 1 / mask_spp).
        strand_radius: render radius in metres; None -> :func:`default_strand_radius`
            (or the per-point physical thickness / 2 where larger).
        hair_color: a name in HAIR_COLORS or (eumelanin, pheomelanin).
        seed: base sampler seed; view i uses seed * 100003 + i (deterministic).
        max_depth: path length of the RGB pass (see MAX_DEPTH).
        melanin_jitter: std of the log per-strand melanin multiplier (module docstring;
            0: one uniform colour). Seeded by ``seed``.
        sampler: pixel sampler of the RGB pass, "multijitter" (stratified) or "independent"
            (the label pass always uses "independent" at ``mask_spp``).
    Returns:
        one :class:`RenderedView` per camera, in order.
    """
    v, f = _validate(bust_vertices, bust_faces, strands, cameras)
    if int(spp) < 1 or int(mask_spp) < 1 or int(max_depth) < 2:
        raise ValueError(f"synth/render.py render_views: need spp >= 1, mask_spp >= 1, max_depth >= 2, "
                         f"got {spp}, {mask_spp}, {max_depth}")
    if sampler not in RGB_SAMPLERS:
        raise ValueError(f"synth/render.py render_views: sampler must be one of {RGB_SAMPLERS}, got {sampler!r}")
    if not (isinstance(melanin_jitter, (int, float)) and math.isfinite(melanin_jitter) and 0 <= melanin_jitter <= 2):
        raise ValueError(f"synth/render.py render_views: melanin_jitter must be in [0, 2], got {melanin_jitter!r}")
    rgb_spp = multijitter_count(int(spp)) if sampler == "multijitter" else int(spp)
    if strand_radius is None:
        radius: np.ndarray | float = default_strand_radius(strands, cameras)
        if strands.thickness is not None:
            radius = np.maximum(radius, 0.5 * strands.thickness.astype(np.float64))
    elif not (math.isfinite(strand_radius) and strand_radius > 0):
        raise ValueError(f"synth/render.py render_views: strand_radius must be > 0 metres, got {strand_radius!r}")
    else:
        radius = float(strand_radius)
    mi = _mitsuba()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="hairlib_synth_") as tmp:
        shaded, labels, n_curves = _build_scenes(v, f, strands, radius, hair_color, Path(tmp), max_depth,
                                                 float(melanin_jitter), int(seed))
    log.info("render: scenes built in %.1f s (%d faces, %d curves, radius %.3g mm, variant %s)",
             time.perf_counter() - t0, len(f), n_curves, 1e3 * float(np.max(radius)), mi.variant())
    views = []
    for i, cam in enumerate(cameras):
        t1 = time.perf_counter()
        s = int(seed) * 100003 + i
        rgb_sensor = mi.load_dict(sensor_dict(cam, spp=rgb_spp, sampler=sampler))
        rgb = np.array(mi.render(shaded, sensor=rgb_sensor, seed=s), dtype=np.float32)[..., :3]
        lab_sensor = mi.load_dict(sensor_dict(cam, spp=int(mask_spp)))
        mi.render(labels, sensor=lab_sensor, seed=s)
        ch = _channels(lab_sensor)
        hair = np.clip(_pick(ch, "alb.R"), 0.0, 1.0)
        bust = np.clip(_pick(ch, "alb.G"), 0.0, 1.0)
        cover = hair + bust
        over = cover > 1.0
        hair[over] /= cover[over]
        bust[over] /= cover[over]
        cover = np.minimum(cover, 1.0)
        pos = np.stack([_pick(ch, f"pos.{k}") for k in "XYZ"], -1).astype(np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            # coverage-weighted world position -> mean position of the hits; z is linear in it
            z = (pos / cover[..., None]) @ np.asarray(cam.R, np.float64)[2] + float(np.asarray(cam.t)[2])
        depth = np.where(cover > 0.5 / int(mask_spp), z, np.inf)
        views.append(RenderedView(srgb_encode(rgb), hair.astype(np.float32), bust.astype(np.float32), depth.astype(np.float32)))
        log.info("render: view %d/%d in %.2f s (hair %.1f%%, bust %.1f%% of pixels)", i + 1, len(cameras),
                 time.perf_counter() - t1, 100 * float(hair.mean()), 100 * float(bust.mean()))
    return views
