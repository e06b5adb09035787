"""Fast rendering of a scene with exact ground truth, and the exact optical flow.

Each wall is a plane, so it maps to the image by a homography
(:mod:`gapflyt.sim.projection`): the texture is warped with one
``cv2.warpPerspective`` from a mip level chosen so that minification does not
alias (:mod:`gapflyt.sim.texturing`). The gap polygon maps to the image by the
same homography (lines stay lines), so its exact outline in the image is the
projection of its vertices; its per-pixel coverage is computed analytically
along image rows (:mod:`gapflyt.sim.gap_coverage`) and used as the alpha that
composites the background into the foreground. Inverse depth of a plane is
affine in pixel coordinates, which gives the depth map in closed form. Walls
with relief are rendered by :mod:`gapflyt.sim.relief`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial

import cv2
import numpy as np

from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, Pose
from gapflyt.sim.gap_coverage import frame_geometry, gap_masks_by_hole
from gapflyt.sim.projection import (
    depth_from_coefficients,
    inverse_depth_at,
    inverse_depth_coefficients,
    pixel_grid,
    wall_homography,
)
from gapflyt.sim.relief import render_relief_exact
from gapflyt.sim.scene import Scene
from gapflyt.sim.shapes import as_rng
from gapflyt.sim.texturing import render_wall

__all__ = ["SUPERSAMPLE_BELOW_PX", "Effects", "RenderedFrame", "apply_effects", "render", "true_flow"]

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
        """True when the effects leave an image unchanged."""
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
        Ground-truth opening G: pixels where the background is seen through a
        gap (coverage >= 0.5); all the gaps together.
    depth : ndarray of float32, shape (H, W)
        Camera z of the visible surface, metres.
    pose : Pose
    camera : PinholeCamera
    gap_coverage : ndarray of float32, shape (H, W)
        Fraction of each pixel covered by the gap, in [0, 1].
    gap_masks : tuple of ndarray of bool, shape (H, W)
        `gap_mask` split by gap, one per ``scene.foreground.holes`` (all
        False for a gap out of view); ``(gap_mask,)`` for one gap, ``()`` for none.
    """

    image: np.ndarray
    gap_mask: np.ndarray
    depth: np.ndarray
    pose: Pose
    camera: PinholeCamera
    gap_coverage: np.ndarray | None = None
    gap_masks: tuple = ()

    @property
    def main_gap_index(self) -> int | None:
        """Index into `gap_masks` of the main gap, the one largest in this image; None without a gap in view."""
        areas = [int(m.sum()) for m in self.gap_masks]
        if not areas or max(areas) == 0:
            return None
        return int(np.argmax(areas))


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
        exact = partial(render_relief_exact, relief=relief)
    image, gap_mask, depth, coverage_full = _render_sensor(scene, camera, pose, exact)
    if effects is not None and not effects.is_identity:
        if rng is None:
            entropy = np.frombuffer(np.concatenate([pose.position, pose.rotation.ravel()]).tobytes(), np.uint32)
            rng = np.random.default_rng(np.random.SeedSequence(entropy.tolist()))
        image = apply_effects(image, effects, rng)
    gap_masks = gap_masks_by_hole(scene, camera, pose, gap_mask)
    return RenderedFrame(image, gap_mask, depth, pose, camera, coverage_full, gap_masks)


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
    """Noise-free image, gap mask, depth and coverage of flat walls at the sensor's own resolution."""
    geo = frame_geometry(scene, camera, pose)
    image = render_wall(scene.foreground, camera, pose)
    xs, ys = pixel_grid(camera)
    depth = depth_from_coefficients(geo.fg_inv_depth, xs, ys).astype(np.float32)
    gap_mask = np.zeros(camera.shape, bool)
    coverage_full = np.zeros(camera.shape, np.float32)
    if geo.bbox is not None:
        y0, y1, x0, x1 = geo.bbox
        bg = scene.background
        bg_coef = inverse_depth_coefficients(bg, camera, pose)
        box = np.array([[x0 - 0.5, y0 - 0.5], [x1 - 0.5, y0 - 0.5], [x1 - 0.5, y1 - 0.5], [x0 - 0.5, y1 - 0.5]])
        inv_bg, inv_fg = inverse_depth_at(bg_coef, box), inverse_depth_at(geo.fg_inv_depth, box)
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
        bg_depth = depth_from_coefficients(bg_coef, xs[:, x0:x1], ys[y0:y1])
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
    geo = frame_geometry(scene, camera, pose0)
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
    """Flow (H, W, 2) of the pixels `gx`, `gy` if they all saw the plane of `wall`; NaN behind camera 1."""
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
