"""Texturing a wall: its texture warped into the image from the right mip level.

The texture tiles the infinite wall plane by reflection. One
``cv2.warpPerspective`` from a window of the reflected tiling renders a wall;
very oblique walls, whose window would be huge, are remapped per pixel.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from gapflyt.geometry.camera import PinholeCamera, Pose
from gapflyt.sim.projection import apply_homography, wall_homography
from gapflyt.sim.scene import Wall

__all__ = ["reflected_window", "render_wall", "texture_to_wall"]

#: Texel coordinates that warpPerspective can address (it stores them as int16).
_MAX_TEXEL_COORD = 30000.0
#: Largest texture window cut for one warp; obliquely seen walls need more and
#: take the slower per-pixel path instead.
_MAX_WINDOW_TEXELS = 4 * 1024 * 1024


def texture_to_wall(wall: Wall, level: int) -> np.ndarray:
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

    The mip level is chosen from the texel footprint of one pixel at the
    middle of the region, so minification does not alias.

    Parameters
    ----------
    wall : Wall
    camera : PinholeCamera
    pose : Pose
    bbox : (int, int, int, int), optional
        ``(y0, y1, x0, x1)`` (end exclusive) of the pixels to render; default the whole image.

    Returns
    -------
    ndarray of uint8, shape (y1 - y0, x1 - x0, 3)
    """
    y0, y1, x0, x1 = bbox if bbox is not None else (0, camera.height, 0, camera.width)
    out_w, out_h = x1 - x0, y1 - y0
    img_from_wall = wall_homography(wall, camera, pose)
    wall_from_img = np.linalg.inv(img_from_wall)
    offset = np.array([[1.0, 0.0, x0], [0.0, 1.0, y0], [0.0, 0.0, 1.0]])
    tex_from_img0 = np.linalg.inv(texture_to_wall(wall, 0)) @ wall_from_img @ offset
    # Mip level from the texel footprint of one pixel at the middle of the region.
    c = np.array([[out_w / 2.0, out_h / 2.0], [out_w / 2.0 + 1, out_h / 2.0], [out_w / 2.0, out_h / 2.0 + 1]])
    t = apply_homography(tex_from_img0, c)
    (ax, ay), (bx, by) = t[1] - t[0], t[2] - t[0]
    texels_per_px = math.sqrt(abs(ax * by - ay * bx))
    pyramid = wall.texture.pyramid()
    level = 0 if texels_per_px <= 1.19 else int(math.ceil(math.log2(texels_per_px) - 0.25))
    level = min(level, len(pyramid) - 1)
    src = pyramid[level]
    th, tw = src.shape[:2]
    m = np.linalg.inv(texture_to_wall(wall, level)) @ wall_from_img @ offset
    # Reflection tiling repeats every 2 texture sides: shift the texel
    # coordinates by whole periods so they stay in warpPerspective's int16 range.
    tc = apply_homography(m, np.array([[out_w / 2.0, out_h / 2.0]]))[0]
    shift = np.array([[1.0, 0.0, -2 * tw * math.floor(tc[0] / (2 * tw))],
                      [0.0, 1.0, -2 * th * math.floor(tc[1] / (2 * th))], [0.0, 0.0, 1.0]])
    m = shift @ m
    corners = apply_homography(m, np.array([[-1.0, -1.0], [out_w, -1.0], [out_w, out_h], [-1.0, out_h]]))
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
    """Rows y0:y1 and columns x0:x1 of the infinite reflection tiling of `src` (BORDER_REFLECT).

    Parameters
    ----------
    src : ndarray, shape (H, W) or (H, W, C)
    y0, y1, x0, x1 : int
        Window in the tiling's coordinates (may be negative or beyond the size).

    Returns
    -------
    ndarray, shape (y1 - y0, x1 - x0) or (y1 - y0, x1 - x0, C), contiguous
    """
    rows = [src[s] for s in _reflected_slices(y0, y1, src.shape[0])]
    band = rows[0] if len(rows) == 1 else np.concatenate(rows, axis=0)
    cols = [band[:, s] for s in _reflected_slices(x0, x1, src.shape[1])]
    return np.ascontiguousarray(cols[0] if len(cols) == 1 else np.concatenate(cols, axis=1))
