"""Where the flow cannot be trusted, the opening is decided by what encloses it.

On a textureless surface (a blank wall, a dark room seen through the gap)
optical flow has nothing to match: DIS's variational step fills such areas
with the motion of their textured surroundings. Seen through a gap, a blank
far side thus gets the near wall's flow from its rim inwards, and TS²P sees
only a small far blob in its middle: the opening comes out far too small.

The geometry settles it anyway. The near wall is the occluder and carries
the texture that gave its flow; a blank region that the opening's far blob
lies in, and that the wall encloses on every side (it does not reach the
image border), is the far side seen through the gap: the whole region
belongs to the opening. Where the wall itself is blank, its blank areas run
into the border or are far larger than the blob, and are left alone.

Texture is the smaller eigenvalue of the structure tensor (gray levels per
pixel, averaged over a window that is a share of the image diagonal), at the
analysis size, so it does not depend on the input's size.
"""

from __future__ import annotations

import cv2
import numpy as np

from gapflyt.geometry.morphology import disk, fill_holes, radius_from_fraction

__all__ = [
    "MIN_FLOW_TEXTURE", "TEXTURE_WINDOW_FRACTION", "MIN_SHARE_OF_OPENING", "MAX_GROWTH",
    "texture_strength", "gradient_energy", "blank_pixels", "untrusted_flow", "untrusted_flow_near", "may_extend",
    "extend_into_textureless",
]

#: Structure-tensor texture (smaller eigenvalue's root, gray levels per pixel)
#: below which 8-bit frames give flow no grip: one gray level per pixel is the
#: quantisation step of the images themselves.
MIN_FLOW_TEXTURE = 1.0

#: Window of the structure tensor, as a share of the image diagonal.
TEXTURE_WINDOW_FRACTION = 0.01

#: A blank region joins the opening when it holds at least this share of the
#: opening found by the flow (the far blob lies in it, not beside it).
MIN_SHARE_OF_OPENING = 0.3

#: ... and when it is at most this many times the opening's area: the flow
#: found part of the far side, not a speck of a blank wall.
MAX_GROWTH = 6.0


def _sobel_gradient(gray: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(∂x, ∂y) of `gray` by the 3×3 Sobel kernel, float32 (h, w) each, gray levels per pixel."""
    img = gray.astype(np.float32)
    return (cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3, scale=0.125),
            cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3, scale=0.125))


def texture_strength(gray: np.ndarray, diag: float) -> np.ndarray:
    """Root of the structure tensor's smaller eigenvalue, float32 (h, w), gray levels per pixel.

    Parameters
    ----------
    gray : ndarray of uint8, shape (h, w)
    diag : float
        Image diagonal, pixels (sets the window).
    """
    gx, gy = _sobel_gradient(gray)
    window = 2 * radius_from_fraction(TEXTURE_WINDOW_FRACTION, diag) + 1
    jxx = cv2.blur(gx * gx, (window, window))
    jyy = cv2.blur(gy * gy, (window, window))
    jxy = cv2.blur(gx * gy, (window, window))
    smaller = 0.5 * (jxx + jyy - np.sqrt((jxx - jyy) ** 2 + 4.0 * jxy * jxy))
    return np.sqrt(np.maximum(smaller, 0.0)).astype(np.float32)


def blank_pixels(gray: np.ndarray) -> np.ndarray:
    """Bool (h, w): pixels blank at their own scale, whose gradient (root of the 3×3 mean of the squared
    Sobel gradient, gray levels per pixel) is below :data:`MIN_FLOW_TEXTURE`.

    Unlike :func:`untrusted_flow`, which averages over a window, this does
    not see the texture of a wall a few pixels away: the far side seen
    through a gap stays blank up to about two pixels from its edge.

    Parameters
    ----------
    gray : ndarray of uint8, shape (h, w)
    """
    return gradient_energy(gray) < MIN_FLOW_TEXTURE**2


def gradient_energy(gray: np.ndarray) -> np.ndarray:
    """Float32 (h, w): a pixel's own texture, the 3×3 mean of its squared Sobel gradient, (gray levels per pixel)².

    Parameters
    ----------
    gray : ndarray of uint8, shape (h, w)
    """
    gx, gy = _sobel_gradient(gray)
    return cv2.blur(gx * gx + gy * gy, (3, 3))


def untrusted_flow(gray: np.ndarray, diag: float) -> np.ndarray:
    """Bool (h, w): where the image is too blank for the flow (:data:`MIN_FLOW_TEXTURE`)."""
    return texture_strength(gray, diag) < MIN_FLOW_TEXTURE


def untrusted_flow_near(gray: np.ndarray, diag: float, mask: np.ndarray, reach_px: int = 3) -> np.ndarray:
    """:func:`untrusted_flow` within `reach_px` of `mask`'s bounding box, False farther away.

    The texture is computed on that box grown by the filters' reach (the
    Sobel kernel's pixel and the window's radius) and a margin, so that
    within `reach_px` of the box it is the whole image's, bit for bit; the
    opening's extension test (:func:`may_extend`) and what refinement keeps
    of it read no farther.
    """
    h, w = gray.shape
    margin = reach_px + 2 + radius_from_fraction(TEXTURE_WINDOW_FRACTION, diag)
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    near = np.zeros((h, w), bool)
    if rows.size == 0:
        return near
    box = (slice(max(0, rows[0] - margin), min(h, rows[-1] + margin + 1)),
           slice(max(0, cols[0] - margin), min(w, cols[-1] + margin + 1)))
    near[box] = untrusted_flow(gray[box], diag)
    return near


def may_extend(opening: np.ndarray, untrusted: np.ndarray) -> bool:
    """Whether the blank regions could hold :data:`MIN_SHARE_OF_OPENING` of `opening` (else
    :func:`extend_into_textureless` leaves it as it is). Reads `untrusted` within 2 px of `opening` only."""
    area = np.count_nonzero(opening)
    if area == 0 or not untrusted.any():
        return False
    # Small specks of texture inside the blank far side do not split it.
    blank = cv2.morphologyEx(untrusted.astype(np.uint8), cv2.MORPH_CLOSE, disk(1))
    # The blank regions together hold this many of the opening's pixels: when
    # that is below the share, none of them can qualify.
    return np.count_nonzero(blank[opening]) >= MIN_SHARE_OF_OPENING * area


def extend_into_textureless(opening: np.ndarray, untrusted: np.ndarray, max_area: float,
                            gray: np.ndarray | None = None) -> np.ndarray:
    """`opening` joined with the enclosed blank regions its far blob lies in.

    Parameters
    ----------
    opening : ndarray of bool, shape (h, w)
        The opening found by the flow.
    untrusted : ndarray of bool, shape (h, w)
        :func:`untrusted_flow` of the reference.
    max_area : float
        Largest accepted opening, pixels.
    gray : ndarray of uint8, shape (h, w), optional
        The reference the texture was measured on: with it, the joined far
        side is grown to its edge through the pixels blank at their own scale
        (:func:`blank_pixels`).

    Returns
    -------
    ndarray of bool, shape (h, w)
        `opening` itself when no blank region qualifies.
    """
    if not may_extend(opening, untrusted):
        return opening
    area = np.count_nonzero(opening)
    blank = cv2.morphologyEx(untrusted.astype(np.uint8), cv2.MORPH_CLOSE, disk(1))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(blank, connectivity=4)
    h, w = opening.shape
    shares = np.bincount(labels[opening], minlength=n)
    grown = opening.copy()
    joined = []
    for lab in np.nonzero(shares >= MIN_SHARE_OF_OPENING * area)[0]:
        if lab == 0:
            continue
        x, y, bw, bh, size = (int(v) for v in stats[lab])
        touches_border = x == 0 or y == 0 or x + bw == w or y + bh == h
        if touches_border or size > MAX_GROWTH * area or size > max_area:
            continue
        joined.append(lab)
        grown |= labels == lab
    if grown is opening or np.array_equal(grown, opening):
        return opening
    extended = fill_holes(_without_thin_parts(grown, opening))
    if gray is None:
        return extended
    return extended | _blank_reach(np.isin(labels, joined) & extended, gray)


def _blank_reach(far_side: np.ndarray, gray: np.ndarray) -> np.ndarray:
    """`far_side` grown through :func:`blank_pixels` by the reach of the texture window (bool, (h, w)).

    :func:`untrusted_flow` marks a pixel only when its whole window is blank,
    so a blank far side is found short of its edge by the window's radius
    and the Sobel kernel's pixel. Its blank pixels within that reach belong
    to it: the textured wall ends where its texture starts, not a window
    earlier.
    """
    h, w = gray.shape
    reach = radius_from_fraction(TEXTURE_WINDOW_FRACTION, float(np.hypot(h, w))) + 1
    allowed = (blank_pixels(gray) | far_side).astype(np.uint8)
    grown = far_side.astype(np.uint8)
    step = np.ones((3, 3), np.uint8)
    for _ in range(reach):
        grown = cv2.dilate(grown, step) & allowed
    return grown.astype(bool)


def _without_thin_parts(grown: np.ndarray, opening: np.ndarray) -> np.ndarray:
    """`grown` less the blank parts narrower than the texture window, and what they alone joined to `opening`.

    Texture is measured over a window (:data:`TEXTURE_WINDOW_FRACTION` of
    the diagonal): a blank strip narrower than it is a stretch of weak wall
    texture between two textured ones, not a far side seen through the gap,
    which the wall encloses as a solid region. Such strips would join the
    opening to the blank specks of the wall around it.
    """
    radius = radius_from_fraction(TEXTURE_WINDOW_FRACTION, float(np.hypot(*grown.shape)))
    solid = cv2.morphologyEx(grown.astype(np.uint8), cv2.MORPH_OPEN, disk(radius)).astype(bool)
    kept = opening | (solid & ~opening)
    _, labels = cv2.connectedComponents(kept.astype(np.uint8), connectivity=8)
    touching = np.unique(labels[opening])
    return np.isin(labels, touching[touching > 0])
