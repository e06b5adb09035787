"""Fast rendering of a scene with exact ground truth.

Each wall is a plane, so it maps to the image by a homography: the texture is
warped with one ``cv2.warpPerspective`` from a mip level chosen so that
minification does not alias. The gap polygon maps to the image by the same
homography (lines stay lines), so its exact outline in the image is the
projection of its vertices; its per-pixel coverage is computed analytically
along image rows (exact horizontally, 8 sub-rows vertically) and used as the
alpha that composites the background into the foreground. Inverse depth of a
plane is affine in pixel coordinates, which gives the depth map in closed form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, Pose
from gapflyt.sim.scene import Scene, Wall
from gapflyt.sim.shapes import as_rng

#: Sub-rows per pixel row when integrating the gap coverage.
COVERAGE_SUBROWS = 8
#: Pixels beyond the image border that the clipped gap outline may reach.
CLIP_MARGIN_PX = 2.0
#: Texel coordinates that warpPerspective can address (it stores them as int16).
_MAX_TEXEL_COORD = 30000.0
#: Largest texture window cut for one warp; obliquely seen walls need more and
#: take the slower per-pixel path instead.
_MAX_WINDOW_TEXELS = 4 * 1024 * 1024


#: Sensors whose shorter side is below this many pixels are rendered
#: supersampled and area-averaged (see :func:`_render_sensor`).
SUPERSAMPLE_BELOW_PX = 160

@dataclass(frozen=True)
class Effects:
    """Image degradations, applied in this order: blur, brightness, noise.

    Parameters
    ----------
    noise_sigma : float
        Standard deviation of additive Gaussian noise, grey levels (0-255 scale).
    blur_sigma_px : float
        Gaussian blur (defocus) sigma, pixels.
    brightness_gain : float
        Multiplies intensities.
    brightness_offset : float
        Added to intensities after the gain, grey levels (0-255 scale).
    """

    noise_sigma: float = 0.0
    blur_sigma_px: float = 0.0
    brightness_gain: float = 1.0
    brightness_offset: float = 0.0

    def __post_init__(self):
        for name in ("noise_sigma", "blur_sigma_px", "brightness_gain", "brightness_offset"):
            val = getattr(self, name)
            if not isinstance(val, (int, float, np.integer, np.floating)) or not math.isfinite(val):
                raise InvalidInputError(f"Effects.{name} must be a finite number, got {val!r}")
        for name in ("noise_sigma", "blur_sigma_px", "brightness_gain"):
            if getattr(self, name) < 0:
                raise InvalidInputError(f"Effects.{name} must be >= 0, got {getattr(self, name)}")

    @property
    def is_identity(self) -> bool:
        return (self.noise_sigma == 0 and self.blur_sigma_px == 0
                and self.brightness_gain == 1 and self.brightness_offset == 0)


@dataclass(frozen=True, eq=False)
class RenderedFrame:
    """One rendered image with its ground truth.

    Attributes
    ----------
    image : ndarray of uint8, shape (H, W, 3)
        RGB image.
    gap_mask : ndarray of bool, shape (H, W)
        Ground-truth opening G: pixels where the background is seen through the
        gap (coverage >= 0.5).
    depth : ndarray of float32, shape (H, W)
        Camera z of the visible surface, metres.
    pose : Pose
    camera : PinholeCamera
    gap_coverage : ndarray of float32, shape (H, W)
        Fraction of each pixel covered by the gap, in [0, 1].
    """

    image: np.ndarray
    gap_mask: np.ndarray
    depth: np.ndarray
    pose: Pose
    camera: PinholeCamera
    gap_coverage: np.ndarray | None = None


# --------------------------------------------------------------------------- geometry


def wall_homography(wall: Wall, camera: PinholeCamera, pose: Pose) -> np.ndarray:
    """Homography (3, 3) from wall coordinates ``(u, v, 1)`` (metres) to image pixels."""
    r_cw = pose.rotation.T
    m = np.column_stack([wall.u_axis, wall.v_axis, wall.center - pose.position])
    return camera.K @ r_cw @ m


def inverse_depth_coefficients(wall: Wall, camera: PinholeCamera, pose: Pose) -> np.ndarray:
    """``(a, b, c)`` with ``1 / Z = a x + b y + c`` for pixel ``(x, y)`` on the wall's plane."""
    r_cw = pose.rotation.T
    n_c = r_cw @ wall.normal
    d = float(n_c @ (r_cw @ (wall.center - pose.position)))
    if abs(d) < 1e-9:
        raise InvalidInputError("the camera lies on a wall plane; move it off the wall")
    return (n_c @ np.linalg.inv(camera.K)) / d


def _inverse_depth_at(coef: np.ndarray, xy: np.ndarray) -> np.ndarray:
    return xy[:, 0] * coef[0] + xy[:, 1] * coef[1] + coef[2]


def _image_corners(camera: PinholeCamera, margin: float) -> np.ndarray:
    lo_x, lo_y = -0.5 - margin, -0.5 - margin
    hi_x, hi_y = camera.width - 0.5 + margin, camera.height - 0.5 + margin
    return np.array([[lo_x, lo_y], [hi_x, lo_y], [hi_x, hi_y], [lo_x, hi_y]])


def _apply_h(h: np.ndarray, xy: np.ndarray) -> np.ndarray:
    p = xy @ h[:, :2].T + h[:, 2]
    return p[:, :2] / p[:, 2:3]


def _polygons(geom: BaseGeometry) -> list[Polygon]:
    if geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    if isinstance(geom, MultiPolygon):
        return list(geom.geoms)
    return [g for part in getattr(geom, "geoms", []) for g in _polygons(part)]


@dataclass
class _Geometry:
    fg_h: np.ndarray  # wall (u, v) -> pixels, foreground
    fg_inv_depth: np.ndarray  # (a, b, c)
    rings: list[np.ndarray]  # gap outline rings in pixels, clipped near the image
    bbox: tuple[int, int, int, int] | None  # y0, y1, x0, x1 (exclusive) of the gap's pixels
    coverage: np.ndarray | None  # (y1 - y0, x1 - x0) float32


def _frame_geometry(scene: Scene, camera: PinholeCamera, pose: Pose) -> _Geometry:
    if not isinstance(scene, Scene):
        raise InvalidInputError(f"scene must be a Scene, got {type(scene).__name__}")
    if not isinstance(camera, PinholeCamera):
        raise InvalidInputError(f"camera must be a PinholeCamera, got {type(camera).__name__}")
    if not isinstance(pose, Pose):
        raise InvalidInputError(f"pose must be a Pose, got {type(pose).__name__}")
    fg = scene.foreground
    coef = inverse_depth_coefficients(fg, camera, pose)
    corners = _image_corners(camera, CLIP_MARGIN_PX)
    if np.any(_inverse_depth_at(coef, corners) <= 1e-6):
        raise InvalidInputError(
            "the foreground wall does not cover the whole view: it is behind the camera or seen "
            "(nearly) edge-on; check the wall distance, tilt and the camera pose"
        )
    h = wall_homography(fg, camera, pose)
    rings: list[np.ndarray] = []
    bbox = coverage = None
    if fg.hole is not None:
        # Clip the hole to the part of the wall that the (slightly enlarged)
        # image shows, so projected coordinates stay small and finite.
        view = Polygon(_apply_h(np.linalg.inv(h), corners))
        for poly in _polygons(fg.hole.intersection(view)):
            for ring in (poly.exterior, *poly.interiors):
                rings.append(_apply_h(h, np.asarray(ring.coords)[:-1]))
        if rings:
            pts = np.concatenate(rings)
            x0 = max(0, int(math.floor(pts[:, 0].min() + 0.5)))
            x1 = min(camera.width, int(math.floor(pts[:, 0].max() + 0.5)) + 1)
            y0 = max(0, int(math.floor(pts[:, 1].min() + 0.5)))
            y1 = min(camera.height, int(math.floor(pts[:, 1].max() + 0.5)) + 1)
            if x1 > x0 and y1 > y0:
                bbox = (y0, y1, x0, x1)
                coverage = polygon_coverage(rings, bbox)
    return _Geometry(h, coef, rings, bbox, coverage)


def polygon_coverage(rings, bbox, subrows: int = COVERAGE_SUBROWS) -> np.ndarray:
    """Fraction of each pixel covered by a polygon (even-odd rule over all rings).

    Parameters
    ----------
    rings : list of ndarray, shape (N_i, 2)
        Closed rings (last vertex not repeated) in pixel coordinates; pixel
        ``(col, row)`` covers ``[col - 0.5, col + 0.5] x [row - 0.5, row + 0.5]``.
    bbox : (y0, y1, x0, x1)
        Pixel rows ``y0:y1`` and columns ``x0:x1`` to compute.
    subrows : int
        Scan lines per pixel row; horizontally the coverage is exact.

    Returns
    -------
    coverage : ndarray of float32, shape (y1 - y0, x1 - x0)
    """
    y0, y1, x0, x1 = bbox
    n_rows, n_cols = y1 - y0, x1 - x0
    p = np.concatenate(rings)
    q = np.concatenate([np.roll(r, -1, axis=0) for r in rings])
    ys = y0 - 0.5 + (np.arange(n_rows * subrows) + 0.5) / subrows
    ya, yb = p[None, :, 1], q[None, :, 1]
    yy = ys[:, None]
    crosses = ((ya <= yy) & (yy < yb)) | ((yb <= yy) & (yy < ya))
    with np.errstate(divide="ignore", invalid="ignore"):
        x = p[None, :, 0] + (yy - ya) * (q[None, :, 0] - p[None, :, 0]) / (yb - ya)
    x = np.sort(np.where(crosses, x, np.inf), axis=1)
    if x.shape[1] % 2:  # an odd edge count still has an even number of crossings per row
        x = np.concatenate([x, np.full((x.shape[0], 1), np.inf)], axis=1)
    starts, ends = x[:, 0::2], x[:, 1::2]
    valid = np.isfinite(starts) & np.isfinite(ends)
    sub, _ = np.nonzero(valid)
    # Local column coordinates: pixel j covers [j, j + 1].
    a = np.clip(starts[valid] - (x0 - 0.5), 0.0, n_cols)
    b = np.clip(ends[valid] - (x0 - 0.5), 0.0, n_cols)
    keep = b > a
    a, b, row = a[keep], b[keep], sub[keep] // subrows
    ja = np.minimum(np.floor(a).astype(np.int64), n_cols - 1)
    jb = np.minimum(np.floor(b).astype(np.int64), n_cols - 1)
    direct = np.zeros(n_rows * n_cols, np.float64)
    diff = np.zeros(n_rows * (n_cols + 1), np.float64)
    same = ja == jb
    np.add.at(direct, row[same] * n_cols + ja[same], b[same] - a[same])
    d = ~same
    np.add.at(direct, row[d] * n_cols + ja[d], ja[d] + 1 - a[d])
    np.add.at(direct, row[d] * n_cols + jb[d], b[d] - jb[d])
    np.add.at(diff, row[d] * (n_cols + 1) + ja[d] + 1, 1.0)
    np.add.at(diff, row[d] * (n_cols + 1) + jb[d], -1.0)
    full = np.cumsum(diff.reshape(n_rows, n_cols + 1), axis=1)[:, :n_cols]
    cov = (direct.reshape(n_rows, n_cols) + full) / subrows
    return np.clip(cov, 0.0, 1.0).astype(np.float32)


# --------------------------------------------------------------------------- texturing


def _texture_to_wall(wall: Wall, level: int) -> np.ndarray:
    """Matrix (3, 3) from texel ``(col, row, 1)`` at mip `level` to wall ``(u, v, 1)``."""
    tex = wall.texture
    h0, w0 = tex.image.shape[:2]
    m = tex.metres_per_texel
    cx, cy = w0 / 2.0 - 0.5, h0 / 2.0 - 0.5  # texture centre sits at the wall centre
    a = np.array([[m, 0.0, -m * cx], [0.0, -m, m * cy], [0.0, 0.0, 1.0]])
    s = 2.0 ** level
    to_level0 = np.array([[s, 0.0, (s - 1) / 2.0], [0.0, s, (s - 1) / 2.0], [0.0, 0.0, 1.0]])
    return a @ to_level0


def render_wall(wall: Wall, camera: PinholeCamera, pose: Pose, bbox=None) -> np.ndarray:
    """Warp the wall's texture into the image (or into the `bbox` part of it).

    Returns
    -------
    ndarray of uint8, shape (y1 - y0, x1 - x0, 3)
    """
    y0, y1, x0, x1 = bbox if bbox is not None else (0, camera.height, 0, camera.width)
    out_w, out_h = x1 - x0, y1 - y0
    img_from_wall = wall_homography(wall, camera, pose)
    wall_from_img = np.linalg.inv(img_from_wall)
    offset = np.array([[1.0, 0.0, x0], [0.0, 1.0, y0], [0.0, 0.0, 1.0]])
    tex_from_img0 = np.linalg.inv(_texture_to_wall(wall, 0)) @ wall_from_img @ offset
    # Mip level from the texel footprint of one pixel at the middle of the region.
    c = np.array([[out_w / 2.0, out_h / 2.0], [out_w / 2.0 + 1, out_h / 2.0], [out_w / 2.0, out_h / 2.0 + 1]])
    t = _apply_h(tex_from_img0, c)
    (ax, ay), (bx, by) = t[1] - t[0], t[2] - t[0]
    texels_per_px = math.sqrt(abs(ax * by - ay * bx))
    pyramid = wall.texture.pyramid()
    level = 0 if texels_per_px <= 1.19 else int(math.ceil(math.log2(texels_per_px) - 0.25))
    level = min(level, len(pyramid) - 1)
    src = pyramid[level]
    th, tw = src.shape[:2]
    m = np.linalg.inv(_texture_to_wall(wall, level)) @ wall_from_img @ offset
    # Reflection tiling repeats every 2 texture sides: shift the texel
    # coordinates by whole periods so they stay in warpPerspective's int16 range.
    tc = _apply_h(m, np.array([[out_w / 2.0, out_h / 2.0]]))[0]
    shift = np.array([[1.0, 0.0, -2 * tw * math.floor(tc[0] / (2 * tw))],
                      [0.0, 1.0, -2 * th * math.floor(tc[1] / (2 * th))], [0.0, 0.0, 1.0]])
    m = shift @ m
    corners = _apply_h(m, np.array([[-1.0, -1.0], [out_w, -1.0], [out_w, out_h], [-1.0, out_h]]))
    lo, hi = np.floor(corners.min(axis=0)) - 2, np.ceil(corners.max(axis=0)) + 3
    if (np.all(np.isfinite(corners)) and np.abs(corners).max() < _MAX_TEXEL_COORD
            and np.prod(hi - lo) < _MAX_WINDOW_TEXELS):
        # OpenCV samples outside the source per pixel (slow), so cut the
        # reflected window the warp needs and warp from that instead.
        (lx, ly), (hx, hy) = lo, hi
        if lx < 0 or ly < 0 or hx > tw or hy > th:
            src = reflected_window(src, int(ly), int(hy), int(lx), int(hx))
            m = np.array([[1.0, 0.0, -lx], [0.0, 1.0, -ly], [0.0, 0.0, 1.0]]) @ m
        return cv2.warpPerspective(src, m, (out_w, out_h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                   borderMode=cv2.BORDER_REFLECT)
    # Very oblique wall: fold the coordinates into one period per pixel.
    gx, gy = np.meshgrid(np.arange(out_w, dtype=np.float64), np.arange(out_h, dtype=np.float64))
    den = m[2, 0] * gx + m[2, 1] * gy + m[2, 2]
    maps = []
    for row, size in ((0, tw), (1, th)):
        t = (m[row, 0] * gx + m[row, 1] * gy + m[row, 2]) / den
        s = np.mod(t + 0.5, 2 * size)
        maps.append((np.where(s < size, s, 2 * size - s) - 0.5).astype(np.float32))
    return cv2.remap(src, maps[0], maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


def _reflected_slices(lo: int, hi: int, size: int) -> list[slice]:
    """Slices of one axis of length `size` that, concatenated, give indices lo..hi-1 of its reflection tiling."""
    out = []
    i = lo
    while i < hi:
        k = i // size  # which copy; odd copies are mirrored
        end = min(hi, (k + 1) * size)
        a, b = i - k * size, end - k * size
        if k % 2 == 0:
            out.append(slice(a, b))
        else:
            out.append(slice(size - 1 - a, size - 1 - b if size - 1 - b >= 0 else None, -1))
        i = end
    return out


def reflected_window(src: np.ndarray, y0: int, y1: int, x0: int, x1: int) -> np.ndarray:
    """Rows y0:y1 and columns x0:x1 of the infinite reflection tiling of `src` (BORDER_REFLECT)."""
    rows = [src[s] for s in _reflected_slices(y0, y1, src.shape[0])]
    band = rows[0] if len(rows) == 1 else np.concatenate(rows, axis=0)
    cols = [band[:, s] for s in _reflected_slices(x0, x1, src.shape[1])]
    return np.ascontiguousarray(cols[0] if len(cols) == 1 else np.concatenate(cols, axis=1))


# --------------------------------------------------------------------------- public API


def _pixel_grid(camera: PinholeCamera):
    return (np.arange(camera.width, dtype=np.float32)[None, :],
            np.arange(camera.height, dtype=np.float32)[:, None])


def _depth_from(coef, xs, ys) -> np.ndarray:
    return 1.0 / (np.float32(coef[0]) * xs + np.float32(coef[1]) * ys + np.float32(coef[2]))


def render(scene: Scene, camera: PinholeCamera, pose: Pose, effects: Effects | None = None,
           rng=None, *, relief=None) -> RenderedFrame:
    """Render one frame of `scene` with exact ground truth.

    Parameters
    ----------
    scene : Scene
    camera : PinholeCamera
    pose : Pose
    effects : Effects, optional
        Blur, brightness and noise applied to the image only (not the ground truth).
    rng : None, int or numpy.random.Generator
        Noise source. None derives a seed from `pose`, so frames rendered
        from different poses get different but reproducible noise.
    relief : gapflyt.sim.relief.Relief, optional
        Depth relief of the foreground wall (see :mod:`gapflyt.sim.relief`);
        None renders the flat wall.

    Returns
    -------
    RenderedFrame

    Raises
    ------
    InvalidInputError
        If an argument has the wrong type, the foreground wall does not cover
        the view, or the background wall is not behind the foreground where the
        gap is seen.
    """
    if effects is not None and not isinstance(effects, Effects):
        raise InvalidInputError(f"effects must be an Effects or None, got {type(effects).__name__}")
    exact = _render_exact
    if relief is not None:
        from functools import partial

        from gapflyt.sim.relief import render_relief_exact

        exact = partial(render_relief_exact, relief=relief)
    image, gap_mask, depth, coverage_full = _render_sensor(scene, camera, pose, exact)
    if effects is not None and not effects.is_identity:
        if rng is None:
            entropy = np.frombuffer(np.concatenate([pose.position, pose.rotation.ravel()]).tobytes(), np.uint32)
            rng = np.random.default_rng(np.random.SeedSequence(entropy.tolist()))
        image = apply_effects(image, effects, rng)
    return RenderedFrame(image, gap_mask, depth, pose, camera, coverage_full)


def _render_sensor(scene: Scene, camera: PinholeCamera, pose: Pose, exact=None):
    """Noise-free image, gap mask, depth and gap coverage; small sensors are supersampled.

    A sensor pixel integrates the light over its area (a box filter). Mip
    levels of the textures approximate that with a Gaussian, which is right
    for large images but blurs tiny ones (48×72) far more than a real low
    resolution camera would; below ``SUPERSAMPLE_BELOW_PX`` the frame is
    rendered at an odd multiple of the size and area-averaged. `exact` is
    the per-sensor renderer (default: flat walls).
    """
    exact = exact or _render_exact
    factor = int(math.ceil(SUPERSAMPLE_BELOW_PX / min(camera.shape)))
    if factor <= 1:
        return exact(scene, camera, pose)
    factor += 1 - factor % 2  # odd: the central sub-pixel is the pixel centre
    fine = camera.scaled(camera.width * factor, camera.height * factor)
    image, _, depth, coverage = exact(scene, fine, pose)
    size = (camera.width, camera.height)
    image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    coverage = cv2.resize(coverage, size, interpolation=cv2.INTER_AREA)
    depth = np.ascontiguousarray(depth[factor // 2::factor, factor // 2::factor])
    return image, coverage >= 0.5, depth, coverage


def _render_exact(scene: Scene, camera: PinholeCamera, pose: Pose):
    geo = _frame_geometry(scene, camera, pose)
    image = render_wall(scene.foreground, camera, pose)
    xs, ys = _pixel_grid(camera)
    depth = _depth_from(geo.fg_inv_depth, xs, ys).astype(np.float32)
    gap_mask = np.zeros(camera.shape, bool)
    coverage_full = np.zeros(camera.shape, np.float32)
    if geo.bbox is not None:
        y0, y1, x0, x1 = geo.bbox
        bg = scene.background
        bg_coef = inverse_depth_coefficients(bg, camera, pose)
        box = np.array([[x0 - 0.5, y0 - 0.5], [x1 - 0.5, y0 - 0.5], [x1 - 0.5, y1 - 0.5], [x0 - 0.5, y1 - 0.5]])
        inv_bg, inv_fg = _inverse_depth_at(bg_coef, box), _inverse_depth_at(geo.fg_inv_depth, box)
        if np.any(inv_bg <= 1e-6):
            raise InvalidInputError("the background wall is behind the camera where the gap is seen")
        if np.any(inv_bg >= inv_fg):
            raise InvalidInputError(
                "the background wall is not behind the foreground wall where the gap is seen"
            )
        alpha = geo.coverage
        bg_img = render_wall(bg, camera, pose, geo.bbox)
        fg_img = image[y0:y1, x0:x1].astype(np.float32)
        a = alpha[:, :, None]
        image[y0:y1, x0:x1] = np.round(fg_img + a * (bg_img.astype(np.float32) - fg_img)).astype(np.uint8)
        inside = alpha >= 0.5
        gap_mask[y0:y1, x0:x1] = inside
        coverage_full[y0:y1, x0:x1] = alpha
        bg_depth = _depth_from(bg_coef, xs[:, x0:x1], ys[y0:y1])
        depth[y0:y1, x0:x1] = np.where(inside, bg_depth, depth[y0:y1, x0:x1])
    return image, gap_mask, depth, coverage_full


def apply_effects(image: np.ndarray, effects: Effects, rng=None) -> np.ndarray:
    """Apply `effects` to a uint8 RGB image; returns a new uint8 image."""
    out = image
    if effects.blur_sigma_px > 0:
        out = cv2.GaussianBlur(out, (0, 0), effects.blur_sigma_px, borderType=cv2.BORDER_REFLECT)
    out = out.astype(np.float32)
    if effects.brightness_gain != 1 or effects.brightness_offset != 0:
        out = out * np.float32(effects.brightness_gain) + np.float32(effects.brightness_offset)
    if effects.noise_sigma > 0:
        gen = as_rng(rng)
        out = out + gen.standard_normal(out.shape, dtype=np.float32) * np.float32(effects.noise_sigma)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def true_flow(scene: Scene, camera: PinholeCamera, pose0: Pose, pose1: Pose) -> np.ndarray:
    """Exact optical flow from frame 0 to frame 1 for every pixel of frame 0.

    Each pixel is back-projected onto the surface it sees in frame 0 (the
    background inside the ground-truth gap mask, the foreground elsewhere),
    moved to frame 1's camera and re-projected. Occlusion in frame 1 is not
    considered.

    Returns
    -------
    flow : ndarray of float32, shape (H, W, 2)
        ``(dx, dy)`` pixels; NaN where the point is behind camera 1.
    """
    geo = _frame_geometry(scene, camera, pose0)
    if not isinstance(pose1, Pose):
        raise InvalidInputError(f"pose1 must be a Pose, got {type(pose1).__name__}")
    gx, gy = np.meshgrid(np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64))
    flow = _plane_flow(scene.foreground, camera, pose0, pose1, gx, gy)
    if geo.bbox is not None:
        y0, y1, x0, x1 = geo.bbox
        inside = geo.coverage >= 0.5
        bg_flow = _plane_flow(scene.background, camera, pose0, pose1, gx[y0:y1, x0:x1], gy[y0:y1, x0:x1])
        flow[y0:y1, x0:x1][inside] = bg_flow[inside]
    return flow.astype(np.float32)


def _plane_flow(wall, camera, pose0, pose1, gx, gy) -> np.ndarray:
    # Plane-induced homography frame 0 -> frame 1, exact for points on the plane.
    h = wall_homography(wall, camera, pose1) @ np.linalg.inv(wall_homography(wall, camera, pose0))
    h = h / np.linalg.norm(h)
    den = h[2, 0] * gx + h[2, 1] * gy + h[2, 2]
    # Same sign as the frame-0 denominator means in front of camera 1.
    x1 = (h[0, 0] * gx + h[0, 1] * gy + h[0, 2]) / den
    y1 = (h[1, 0] * gx + h[1, 1] * gy + h[1, 2]) / den
    flow = np.stack([x1 - gx, y1 - gy], axis=-1)
    behind = _behind_camera1(wall, camera, pose0, pose1, gx, gy)
    if behind is not None:
        flow[behind] = np.nan
    return flow


def _behind_camera1(wall, camera, pose0, pose1, gx, gy):
    """Boolean mask of pixels whose plane point is behind camera 1 (None if none are)."""
    coef = inverse_depth_coefficients(wall, camera, pose0)
    inv_z = coef[0] * gx + coef[1] * gy + coef[2]
    # Camera-1 z of the point: affine in (x, y) after multiplying by Z0.
    r = pose1.rotation.T @ pose0.rotation
    t = pose1.rotation.T @ (pose0.position - pose1.position)
    kinv = np.linalg.inv(camera.K)
    ray = r[2] @ kinv  # z1 = Z0 * (ray . [x, y, 1]) + t_z
    z1_over_z0 = ray[0] * gx + ray[1] * gy + ray[2] + t[2] * inv_z
    behind = z1_over_z0 <= 0
    return behind if behind.any() else None
