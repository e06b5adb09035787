"""An opening cut at the middle of its own depth step.

The candidate sources cut the depth proxy at levels that are shares of the
whole image's far-side span (and at Ξ's edges). A gap whose far side reads
nearer than the farthest region in view, or whose thin parts the flow smears
towards the wall (the arms of a U, the horns of a crescent, a slot), falls
partly below those levels: the candidate is the gap's farthest core only.

The paper cuts the depth proxy at the middle of the depth step. Done per
candidate, with the step measured at the candidate itself (the median depth
inside it against that of the ring of wall around it), the cut follows the
gap's own contour: the candidate is grown into the connected pixels nearby
that lie beyond that middle. The growth is refused where it leaks (it would
reach the image border, or more than :data:`MAX_STEP_GROWTH` times the
candidate): then the middle of the step does not enclose one gap.
"""

from __future__ import annotations

import cv2
import numpy as np

from gapflyt.geometry.morphology import bounding_slices, fill_holes, signed_distance
from gapflyt.perception.orderstats import median_1d

__all__ = ["MAX_STEP_GROWTH", "ring_radius_px", "levels_on_crop", "step_levels", "grow_to_step_middle"]

#: Growth at the step's middle is kept only up to this many times the candidate's area.
MAX_STEP_GROWTH = 3.0


def ring_radius_px(area: int, diag: float) -> int:
    """Width of the ring of wall around a candidate of `area` pixels, pixels: 2 % of the diagonal, or a
    quarter of its equivalent radius when larger (the candidate checks and the step cut use it)."""
    return int(max(2, round(0.02 * diag), round(0.25 * np.sqrt(area / np.pi))))


def levels_on_crop(sd: np.ndarray, proxy: np.ndarray, area: int, ring_r: int) -> tuple[float, float]:
    """(inside, rim): median depth proxy in a candidate's core and in the ring of wall around it.

    Parameters
    ----------
    sd : ndarray of float32, shape (h, w)
        Signed distance to the candidate's contour on a crop (positive inside).
    proxy : ndarray of float32, shape (h, w)
        The depth proxy on the same crop.
    area : int
        The candidate's area, pixels.
    ring_r : int
        :func:`ring_radius_px` of the candidate.
    """
    core = sd > 0.3 * np.sqrt(area / np.pi)
    inside = core if np.count_nonzero(core) >= 0.1 * area else sd > 0
    ring = (sd <= -2) & (sd > -(ring_r + 2))
    inside_level = float(median_1d(proxy[inside]))
    return inside_level, (float(median_1d(proxy[ring])) if ring.any() else inside_level)


def step_levels(mask: np.ndarray, depth_proxy: np.ndarray, diag: float) -> tuple[float, float]:
    """(inside, rim): median depth proxy in the candidate's core and in the ring of wall around it.

    Parameters
    ----------
    mask : ndarray of bool, shape (h, w)
        The candidate.
    depth_proxy : ndarray of float32, shape (h, w)
    diag : float
        Image diagonal, pixels.
    """
    area = np.count_nonzero(mask)
    ring_r = ring_radius_px(area, diag)
    rows, cols = bounding_slices(mask, ring_r + 3)
    return levels_on_crop(signed_distance(mask[rows, cols]), depth_proxy[rows, cols], area, ring_r)


def _touches_border(mask: np.ndarray, rows: slice, cols: slice, shape: tuple[int, int]) -> bool:
    """Whether `mask` (a crop at `rows`, `cols` of an image of `shape`) reaches the image border."""
    h, w = shape
    return bool((rows.start == 0 and mask[0].any()) or (cols.start == 0 and mask[:, 0].any())
                or (rows.stop == h and mask[-1].any()) or (cols.stop == w and mask[:, -1].any()))


def grow_to_step_middle(mask: np.ndarray, depth_proxy: np.ndarray, diag: float, fraction: float = 0.5,
                        reach_fraction: float = 1.0) -> np.ndarray:
    """`mask` grown into the nearby pixels beyond the middle of its own depth step.

    Parameters
    ----------
    mask : ndarray of bool, shape (h, w)
        An accepted candidate.
    depth_proxy : ndarray of float32, shape (h, w)
    diag : float
        Image diagonal, pixels.
    fraction : float
        In (0, 1): where between the rim's level (0) and the inside's (1) the step is cut.
    reach_fraction : float
        The growth stays within this many equivalent radii of the candidate.

    Returns
    -------
    ndarray of bool, shape (h, w)
        The grown candidate, holes filled; `mask` itself where the cut leaks
        or the candidate does not stand out from its rim.
    """
    area = np.count_nonzero(mask)
    if area == 0:
        return mask
    ring_r = ring_radius_px(area, diag)
    reach = int(max(2, round(reach_fraction * np.sqrt(area / np.pi))))
    # One crop and one distance map serve the levels and the growth.
    rows, cols = bounding_slices(mask, max(reach + 1, ring_r + 3))
    sub = mask[rows, cols]
    sd = signed_distance(sub)
    proxy = depth_proxy[rows, cols]
    inside, rim = levels_on_crop(sd, proxy, area, ring_r)
    if inside <= rim:
        return mask
    beyond = (proxy > rim + fraction * (inside - rim)) & (sd > -reach)
    n_labels, labels = cv2.connectedComponents((beyond | sub).astype(np.uint8), connectivity=8)
    # The components that hold a pixel of the candidate, by a lookup table over the labels.
    keep = np.zeros(n_labels, bool)
    keep[labels[sub]] = True
    keep[0] = False
    grown_sub = keep[labels]
    if _touches_border(grown_sub, rows, cols, mask.shape) and not _touches_border(sub, rows, cols, mask.shape):
        return mask
    if np.count_nonzero(grown_sub) > MAX_STEP_GROWTH * area:
        return mask
    grown = mask.copy()
    grown[rows, cols] |= grown_sub
    return fill_holes(grown)
