"""Foreground walls with real depth relief: the "bumpy" scenes of the paper's appendix.

The flat renderer maps each wall to the image with one homography. A wall
with relief is the flat wall displaced along its normal (towards the viewer)
by a smooth height field ``h(u, v)`` in [0, amplitude]. Each pixel's ray is
intersected with that surface by a few fixed-point steps (intersect the plane
offset by the current height, read the height there, repeat), which converge
because the bumps are smooth and shallow. The colour and the gap coverage at
the hit point ``(u, v)`` are read from a flat rendering of the wall on a
slightly larger sensor, so texturing, mip levels and the antialiased gap
outline are the flat renderer's own; the background is seen directly.

The gap is cut through the bumpy sheet along its normal, so its outline in
wall coordinates is unchanged; its image moves by the parallax of the rim's
height. :func:`gapflyt.sim.true_flow` and the gap-in-view checks still use
the flat wall (the relief shifts the outline by a few pixels at most).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, Pose
from gapflyt.sim.gap_coverage import frame_geometry
from gapflyt.sim.projection import (
    depth_from_coefficients,
    inverse_depth_coefficients,
    pixel_grid,
    wall_homography,
)
from gapflyt.sim.scene import Scene, Wall
from gapflyt.sim.texturing import render_wall

__all__ = ["RAY_STEPS", "Relief", "render_relief_exact"]

#: Fixed-point steps of the ray–surface intersection; the error shrinks by the
#: slope times the ray obliquity per step (< 0.4 for the default relief, so
#: 5 steps leave < 0.5 mm).
RAY_STEPS = 5


@dataclass(frozen=True)
class Relief:
    """A smooth bump field on the foreground wall.

    ``h(u, v) = amplitude * (1 + S(u, v) / Σ|a_k|) / 2`` with ``S`` a sum of
    `n_waves` cosines of random direction, phase and weight, with
    wavelengths between 0.7 and 1.4 times `wavelength_m`: a smooth relief
    in [0, amplitude], like crumpled paper glued on the wall.

    Parameters
    ----------
    amplitude_m : float
        Largest protrusion towards the viewer, metres.
    wavelength_m : float
        Typical bump spacing, metres.
    seed : int
        Seed of the waves' directions, wavelengths, phases and weights.
    n_waves : int
        Number of cosine waves summed (>= 1).
    """

    amplitude_m: float = 0.08
    wavelength_m: float = 0.3
    seed: int = 0
    n_waves: int = 12

    def __post_init__(self):
        if not (math.isfinite(self.amplitude_m) and self.amplitude_m >= 0):
            raise InvalidInputError(f"amplitude_m must be >= 0, got {self.amplitude_m}")
        if not (math.isfinite(self.wavelength_m) and self.wavelength_m > 0):
            raise InvalidInputError(f"wavelength_m must be > 0, got {self.wavelength_m}")
        if int(self.n_waves) < 1:
            raise InvalidInputError(f"n_waves must be >= 1, got {self.n_waves}")

    def _waves(self):
        rng = np.random.default_rng(self.seed)
        angle = rng.uniform(0, np.pi, self.n_waves)
        k = 2 * np.pi / (self.wavelength_m * rng.uniform(0.7, 1.4, self.n_waves))
        return k * np.cos(angle), k * np.sin(angle), rng.uniform(0, 2 * np.pi, self.n_waves), rng.uniform(0.5, 1.0, self.n_waves)

    def height(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Protrusion (metres, towards the viewer) at wall coordinates `u`, `v` (metres)."""
        ku, kv, phase, weight = self._waves()
        # float32: the relief is a few cm, so 1e-7 relative is far below a pixel.
        u = np.asarray(u, np.float32)
        v = np.asarray(v, np.float32)
        s = np.zeros(np.broadcast(u, v).shape, np.float32)
        arg = np.empty_like(s)
        for a, b, p, w in zip(ku, kv, phase, weight):
            np.multiply(u, np.float32(a), out=arg)
            arg += np.float32(b) * v + np.float32(p)
            np.cos(arg, out=arg)
            arg *= np.float32(w)
            s += arg
        return self.amplitude_m * 0.5 * (1.0 + s / np.float32(weight.sum()))


def _rays(camera: PinholeCamera, pose: Pose):
    """World directions (H, W, 3) with unit camera z, one per pixel centre."""
    xs, ys = np.meshgrid(np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64))
    dirs = np.stack([(xs - camera.cx) / camera.fx, (ys - camera.cy) / camera.fy, np.ones_like(xs)], axis=-1)
    return dirs @ pose.rotation.T


def _hit_points(wall: Wall, relief: Relief, camera: PinholeCamera, pose: Pose):
    """Wall coordinates (u, v) and camera depth of each pixel's hit on the relief surface."""
    rays = _rays(camera, pose)
    normal = wall.normal
    offset = float(normal @ (pose.position - wall.center))
    along = rays @ normal
    if offset <= 0 or np.any(along >= 0):
        raise InvalidInputError("the relief wall must face the camera and cover its whole view")
    rel = pose.position - wall.center
    height = np.zeros(rays.shape[:2])
    for _ in range(RAY_STEPS):
        t = (height - offset) / along
        points = rel + t[..., None] * rays
        u, v = points @ wall.u_axis, points @ wall.v_axis
        height = relief.height(u, v)
    t = (height - offset) / along
    points = rel + t[..., None] * rays
    return points @ wall.u_axis, points @ wall.v_axis, t


def render_relief_exact(scene: Scene, camera: PinholeCamera, pose: Pose, relief: Relief):
    """Noise-free image, gap mask, depth and coverage of `scene` with `relief` on its foreground.

    Same outputs as the flat renderer's per-sensor function, so that
    :func:`gapflyt.sim.render` can supersample and add effects the same way.

    Parameters
    ----------
    scene : Scene
    camera : PinholeCamera
    pose : Pose
    relief : Relief

    Returns
    -------
    image : ndarray of uint8, shape (H, W, 3)
    gap_mask : ndarray of bool, shape (H, W)
        Pixels whose gap coverage is at least 0.5.
    depth : ndarray of float32, shape (H, W)
        Camera z of the visible surface, metres.
    coverage : ndarray of float32, shape (H, W)
        Fraction of each pixel covered by the gap, in [0, 1].

    Raises
    ------
    InvalidInputError
        If the relief wall does not face the camera and cover its whole view,
        or the background is not behind it where the gap is seen.
    """
    fg, bg = scene.foreground, scene.background
    u, v, fg_depth = _hit_points(fg, relief, camera, pose)
    # Flat rendering on a sensor enlarged by the largest parallax the relief
    # can cause, so every hit point has a texel and a coverage value.
    near = float(np.min(fg_depth))
    margin = int(math.ceil(0.5 * math.hypot(camera.width, camera.height) * relief.amplitude_m / near)) + 4
    big = PinholeCamera(camera.width + 2 * margin, camera.height + 2 * margin, camera.fx, camera.fy,
                        camera.cx + margin, camera.cy + margin)
    geo = frame_geometry(scene, big, pose)
    flat = render_wall(fg, big, pose)
    coverage = np.zeros(big.shape, np.float32)
    if geo.bbox is not None:
        y0, y1, x0, x1 = geo.bbox
        coverage[y0:y1, x0:x1] = geo.coverage
    h = wall_homography(fg, big, pose)
    den = h[2, 0] * u + h[2, 1] * v + h[2, 2]
    map_x = ((h[0, 0] * u + h[0, 1] * v + h[0, 2]) / den).astype(np.float32)
    map_y = ((h[1, 0] * u + h[1, 1] * v + h[1, 2]) / den).astype(np.float32)
    fg_img = cv2.remap(flat, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT).astype(np.float32)
    alpha = cv2.remap(coverage, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    bg_img = render_wall(bg, camera, pose).astype(np.float32)
    image = np.round(fg_img + alpha[..., None] * (bg_img - fg_img)).astype(np.uint8)
    gap_mask = alpha >= 0.5
    xs, ys = pixel_grid(camera)
    bg_depth = depth_from_coefficients(inverse_depth_coefficients(bg, camera, pose), xs, ys)
    if np.any(bg_depth[gap_mask] <= fg_depth[gap_mask]):
        raise InvalidInputError("the background wall is not behind the relief wall where the gap is seen")
    depth = np.where(gap_mask, bg_depth, fg_depth).astype(np.float32)
    return image, gap_mask, depth, alpha.astype(np.float32)
