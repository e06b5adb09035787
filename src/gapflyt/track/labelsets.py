"""Label sets F (foreground wall ring) and B (background inside the gap).

GapFlyt (Sec. III-B) does not track the contour of the opening O directly. It
tracks two sets of pixels whose label is certain and that lie on either side of
the uncertainty zone around the contour:

* ``F = (O ⊕ ε1) − (O ⊕ ε2)`` with ``ε1 ⊃ ε2``: a ring of the wall (foreground,
  near) that surrounds the opening at a distance between ``r2`` and ``r1``;
* ``B = O ⊖ ε3``: the inside of the opening shrunk by ``r3`` (the far
  background seen through the gap).

The kernels ``ε_i`` are discs. Dilation and erosion by a disc of radius ``r``
are computed exactly with one Euclidean distance transform each, so their
cost does not grow with the radius.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from gapflyt._shared.validation import as_mask
from gapflyt.errors import InvalidInputError

__all__ = ["LabelSets", "label_sets", "equivalent_diameter_px"]

# Default radii as fractions of the opening's equivalent diameter. The ring F
# starts a little outside the contour (the uncertainty zone of the detection)
# and is wide enough to hold tens of corners; B stays clear of the contour by
# a similar margin.
OUTER_RADIUS_FRACTION = 0.30
INNER_RADIUS_FRACTION = 0.06
CORE_RADIUS_FRACTION = 0.08


@dataclass(frozen=True)
class LabelSets:
    """The two label sets of a detected opening.

    Attributes
    ----------
    foreground : ndarray of bool, shape (H, W)
        F, the ring of wall around the opening.
    background : ndarray of bool, shape (H, W)
        B, the eroded inside of the opening. May be empty for thin openings
        when the core radius was given explicitly.
    outer_radius_px, inner_radius_px, core_radius_px : float
        The radii r1, r2 and r3 of the disc kernels ε1, ε2 and ε3 that were used.
    """

    foreground: np.ndarray
    background: np.ndarray
    outer_radius_px: float
    inner_radius_px: float
    core_radius_px: float


def equivalent_diameter_px(mask: np.ndarray) -> float:
    """Diameter of the disc with the same area as `mask`, in pixels."""
    return float(np.sqrt(4.0 * np.count_nonzero(mask) / np.pi))


def _distance_to(mask_true: np.ndarray) -> np.ndarray:
    """Euclidean distance (px) of every pixel to the nearest True pixel of `mask_true`."""
    # distanceTransform measures the distance to the nearest zero pixel.
    src = np.where(mask_true, 0, 255).astype(np.uint8)
    return cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def label_sets(
    opening,
    outer_radius_px: float | None = None,
    inner_radius_px: float | None = None,
    core_radius_px: float | None = None,
) -> LabelSets:
    """Compute the foreground ring F and background core B of an opening.

    Parameters
    ----------
    opening : array_like of bool, shape (H, W)
        The opening O in the frame where it was detected (nonzero = inside).
    outer_radius_px : float, optional
        Radius r1 of ε1, the outer edge of the ring F, in pixels. Default
        ``0.30 * d`` with ``d`` the equivalent diameter of O.
    inner_radius_px : float, optional
        Radius r2 of ε2, the inner edge of F (the uncertainty margin outside
        the contour), in pixels. Default ``0.06 * d``, at least 1 px.
    core_radius_px : float, optional
        Radius r3 of ε3, by which O is eroded to give B, in pixels. Default
        ``0.08 * d``, at least 1 px; the default shrinks (halving) when it
        would erase B completely (thin openings), down to 0 (B = O).

    Returns
    -------
    LabelSets
        ``foreground`` F and ``background`` B, boolean (H, W) masks.

    Raises
    ------
    InvalidInputError
        If `opening` is not a 2-D mask, is empty (no True pixel), or the radii
        are negative or not ordered ``outer > inner``.

    Notes
    -----
    Pixels outside the image are treated as neither in O nor outside it for
    the erosion: an opening cut by the image border is not eroded from the
    border, since it continues beyond it.
    """
    o = as_mask(opening, "opening")
    if not o.any():
        raise InvalidInputError("opening mask is empty: it has no True pixel, nothing to track")
    d = equivalent_diameter_px(o)
    r1 = OUTER_RADIUS_FRACTION * d if outer_radius_px is None else float(outer_radius_px)
    r2 = max(1.0, INNER_RADIUS_FRACTION * d) if inner_radius_px is None else float(inner_radius_px)
    auto_core = core_radius_px is None
    r3 = max(1.0, CORE_RADIUS_FRACTION * d) if auto_core else float(core_radius_px)
    for name, r in (("outer_radius_px", r1), ("inner_radius_px", r2), ("core_radius_px", r3)):
        if not np.isfinite(r) or r < 0:
            raise InvalidInputError(f"{name} must be a finite radius >= 0 px, got {r}")
    if outer_radius_px is None and r1 <= r2:
        r1 = r2 + max(2.0, 0.1 * d)
    if r1 <= r2:
        raise InvalidInputError(
            f"outer_radius_px ({r1:g}) must exceed inner_radius_px ({r2:g}) so that F is a ring"
        )

    dist_out = _distance_to(o)  # 0 inside O, distance to O outside
    foreground = (dist_out <= r1) & (dist_out > r2)
    dist_in = _distance_to(~o)  # 0 outside O, distance to the outside within O
    background = dist_in > r3
    while auto_core and not background.any() and r3 > 0:
        r3 = r3 / 2.0 if r3 > 0.5 else 0.0
        background = dist_in > r3 if r3 > 0 else o.copy()
    return LabelSets(foreground, background, float(r1), float(r2), float(r3))
