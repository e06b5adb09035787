"""Circular structuring elements whose size scales with the image.

The paper builds its label sets and the contour with circular kernels; every
radius in gapflyt is given as a fraction of the image diagonal so that the same
defaults hold from 384×576 down to 32×48 pixels.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

__all__ = ["disk", "radius_from_fraction", "dilate", "erode", "fill_holes", "signed_distance", "bounding_slices"]


@lru_cache(maxsize=64)
def _disk_cached(radius_px: int) -> np.ndarray:
    size = 2 * radius_px + 1
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    kernel.flags.writeable = False
    return kernel


def disk(radius_px: int) -> np.ndarray:
    """Circular kernel of radius `radius_px` pixels, uint8 (2r+1, 2r+1); r=0 gives 1×1."""
    radius_px = int(radius_px)
    if radius_px < 0:
        raise ValueError(f"kernel radius must be >= 0 px, got {radius_px}")
    return _disk_cached(radius_px)


def radius_from_fraction(fraction: float, diagonal_px: float, minimum_px: int = 1) -> int:
    """Kernel radius in whole pixels: `fraction` of the image diagonal, at least `minimum_px`."""
    return max(int(minimum_px), int(round(fraction * diagonal_px)))


def dilate(mask: np.ndarray, radius_px: int) -> np.ndarray:
    """Binary dilation of a bool mask by a disk of `radius_px` pixels."""
    if radius_px <= 0:
        return mask.astype(bool, copy=True)
    return cv2.dilate(mask.astype(np.uint8), disk(radius_px)) > 0


def erode(mask: np.ndarray, radius_px: int) -> np.ndarray:
    """Binary erosion of a bool mask by a disk of `radius_px` pixels (outside counts as empty)."""
    if radius_px <= 0:
        return mask.astype(bool, copy=True)
    return cv2.erode(mask.astype(np.uint8), disk(radius_px), borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """Fill the holes of every blob of a bool mask (outer contours drawn filled).

    Much faster than a flood fill over the whole image for the large masks of
    a detection; topologically the same as ``scipy.ndimage.binary_fill_holes``
    with 8-connected blobs.
    """
    m8 = np.ascontiguousarray(mask, dtype=np.uint8)
    contours, _ = cv2.findContours(m8, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    out = np.zeros_like(m8)
    if contours:
        cv2.drawContours(out, contours, -1, 1, thickness=cv2.FILLED)
    return out > 0


def signed_distance(mask: np.ndarray) -> np.ndarray:
    """Distance to the contour of `mask`: positive inside, negative outside, float32 px.

    Uses OpenCV's 5×5 chamfer approximation of the Euclidean distance (within
    about 2 %), several times faster than the exact transform and plenty for
    bands a few pixels wide.
    """
    m8 = np.ascontiguousarray(mask, dtype=np.uint8)
    inside = cv2.distanceTransform(m8, cv2.DIST_L2, cv2.DIST_MASK_5)
    outside = cv2.distanceTransform(1 - m8, cv2.DIST_L2, cv2.DIST_MASK_5)
    return inside - outside


def bounding_slices(mask: np.ndarray, margin_px: int) -> tuple[slice, slice]:
    """Row and column slices of the bounding box of `mask`, grown by `margin_px` and clipped."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return slice(0, 0), slice(0, 0)
    h, w = mask.shape
    return (
        slice(max(0, rows[0] - margin_px), min(h, rows[-1] + margin_px + 1)),
        slice(max(0, cols[0] - margin_px), min(w, cols[-1] + margin_px + 1)),
    )
