"""Colour-code optical flow with the Middlebury colour wheel.

The wheel of Baker et al. (IJCV 2011, ``colorcode.cpp`` of the Middlebury flow
SDK) runs through 55 hues sampled more densely where the eye distinguishes
them better: red→yellow 15, yellow→green 6, green→cyan 4, cyan→blue 11,
blue→magenta 13, magenta→red 6. Direction selects the hue, magnitude the
saturation: zero flow is white, the largest flow is fully saturated.
"""

from __future__ import annotations

import numpy as np

from gapflyt.errors import InvalidInputError
from gapflyt.flow.io import UNKNOWN_FLOW_THRESHOLD

__all__ = ["flow_to_color", "middlebury_color_wheel"]


# Number of hues in each segment of the wheel, in order RY, YG, GC, CB, BM, MR.
_SEGMENT_LENGTHS = (15, 6, 4, 11, 13, 6)


def middlebury_color_wheel() -> np.ndarray:
    """The 55-colour Middlebury flow wheel.

    Returns
    -------
    wheel : ndarray of uint8, shape (55, 3)
        RGB colours; row 0 is pure red (flow pointing right, +x) and the hue
        turns through yellow, green, cyan, blue and magenta.
    """
    ry, yg, gc, cb, bm, mr = _SEGMENT_LENGTHS
    wheel = np.zeros((sum(_SEGMENT_LENGTHS), 3), np.uint8)

    def ramp(n: int) -> np.ndarray:
        return np.floor(255.0 * np.arange(n) / n).astype(np.uint8)

    start = 0
    # Each segment holds one channel at 255 and ramps another up or down.
    for length, full, ramped, rising in (
        (ry, 0, 1, True),   # red, green rises
        (yg, 1, 0, False),  # green, red falls
        (gc, 1, 2, True),   # green, blue rises
        (cb, 2, 1, False),  # blue, green falls
        (bm, 2, 0, True),   # blue, red rises
        (mr, 0, 2, False),  # red, blue falls
    ):
        rows = slice(start, start + length)
        wheel[rows, full] = 255
        wheel[rows, ramped] = ramp(length) if rising else 255 - ramp(length)
        start += length
    return wheel


def flow_to_color(flow, max_magnitude: float | None = None) -> np.ndarray:
    """Render a flow field as an RGB image with the Middlebury colour code.

    Parameters
    ----------
    flow : array_like, shape (H, W, 2)
        Flow in pixels, ``[..., 0]`` = dx, ``[..., 1]`` = dy. Pixels whose
        components exceed 1e9 in magnitude or are not finite are unknown and
        drawn black.
    max_magnitude : float, optional
        Flow magnitude, in pixels, drawn fully saturated. Larger flow is
        drawn darkened (x0.75), as in the Middlebury code. Default: the
        largest known magnitude in `flow`, so the colours are relative.
        Pass a fixed value to compare several fields.

    Returns
    -------
    rgb : ndarray of uint8, shape (H, W, 3)
        Colour-coded flow; zero flow is white.

    Raises
    ------
    InvalidInputError
        If `flow` is not a non-empty numeric (H, W, 2) array or
        `max_magnitude` is not a positive finite number.
    """
    arr = np.asarray(flow)
    if arr.dtype == object or not np.issubdtype(arr.dtype, np.number):
        raise InvalidInputError(f"flow has dtype {arr.dtype}, expected a numeric array")
    if arr.ndim != 3 or arr.shape[2] != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise InvalidInputError(f"flow has shape {arr.shape}, expected a non-empty (H, W, 2) array")
    if max_magnitude is not None and not (np.isfinite(max_magnitude) and max_magnitude > 0):
        raise InvalidInputError(
            f"max_magnitude must be a positive finite number of pixels, got {max_magnitude!r}"
        )

    u = arr[..., 0].astype(np.float64)
    v = arr[..., 1].astype(np.float64)
    unknown = ~(np.isfinite(u) & np.isfinite(v))
    unknown |= (np.abs(u) > UNKNOWN_FLOW_THRESHOLD) | (np.abs(v) > UNKNOWN_FLOW_THRESHOLD)
    u = np.where(unknown, 0.0, u)
    v = np.where(unknown, 0.0, v)

    radius = np.hypot(u, v)
    if max_magnitude is None:
        max_magnitude = float(radius.max())
    # Guards all-zero flow; the result is then uniformly white.
    scale = 1.0 / max(max_magnitude, np.finfo(np.float64).eps)
    u, v, radius = u * scale, v * scale, radius * scale

    wheel = middlebury_color_wheel().astype(np.float64) / 255.0
    n_colors = wheel.shape[0]
    # Angle in [-1, 1]; negating u and v puts rightward flow at the red end
    # of the wheel and downward flow at orange-yellow, as in colorcode.cpp.
    angle = np.arctan2(-v, -u) / np.pi
    position = (angle + 1.0) / 2.0 * (n_colors - 1)
    k0 = np.floor(position).astype(np.int64)
    k1 = (k0 + 1) % n_colors
    frac = (position - k0)[..., None]
    color = (1.0 - frac) * wheel[k0] + frac * wheel[k1]

    inside = (radius <= 1.0)[..., None]
    # Inside the unit disc, blend towards white with falling magnitude.
    color = np.where(inside, 1.0 - radius[..., None] * (1.0 - color), color * 0.75)
    rgb = np.floor(255.0 * color).astype(np.uint8)
    rgb[unknown] = 0
    return rgb
