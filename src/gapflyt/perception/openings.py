"""Several openings, a gap that runs out of the image, and how far to trust an opening.

The vehicle flies through the opening it fits through best: openings are
ranked by their largest inscribed ellipse of the vehicle's shape
(:func:`gapflyt.track.safepoint.largest_inscribed_ellipse`, the paper's
safest point), not by their pixel count alone: a long thin slot has many
pixels and no room for the vehicle.

A gap that touches the image border is not fully in view; the vehicle must
move to bring it in. :class:`BorderCut` names the borders and the direction
to move, in image axes.

References
----------
.. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
   "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
   For Quadrotor Flight", IEEE RA-L 2018, Sec. II (a reference frame in
   which the whole gap is visible) and Sec. III-A (the safest point).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gapflyt.track.safepoint import largest_inscribed_ellipse

__all__ = ["BORDER_DIRECTIONS", "RANKING_MAX_SIDE_PX", "BorderCut", "border_cut_of", "vehicle_fit", "rank_openings"]

#: Unit step in image axes (x right, y down) that brings more of a gap cut
#: at each border into view: move (or turn) towards that border.
BORDER_DIRECTIONS = {"left": (-1.0, 0.0), "right": (1.0, 0.0), "top": (0.0, -1.0), "bottom": (0.0, 1.0)}


@dataclass(frozen=True)
class BorderCut:
    """The visible part of a gap that runs out of the image.

    Attributes
    ----------
    edges : tuple of str
        The borders it crosses, of "left", "right", "top", "bottom".
    visible : ndarray of bool, shape (H, W)
        The part of the gap in view.
    move_direction : (float, float)
        Unit vector in image axes (x right, y down): the direction in which
        to move the camera to bring the whole gap into view.
    depth_contrast : float
        How much farther the visible part looks than its rim, minus one.
    """

    edges: tuple[str, ...]
    visible: np.ndarray
    move_direction: tuple[float, float]
    depth_contrast: float

    @property
    def reason(self) -> str:
        """The answer for the user: which border the gap runs out at."""
        names = " and ".join(self.edges)
        plural = "s" if len(self.edges) > 1 else ""
        return f"gap runs out of the image at the {names} edge{plural}: move to bring it into view"

    def summary(self) -> dict:
        """JSON-ready description (no mask)."""
        ys, xs = np.nonzero(self.visible)
        return {
            "edges": list(self.edges),
            "move_direction_xy": [round(v, 4) for v in self.move_direction],
            "visible_area_px": int(self.visible.sum()),
            "visible_bbox_xywh": [int(xs.min()), int(ys.min()), int(np.ptp(xs)) + 1, int(np.ptp(ys)) + 1]
            if xs.size else None,
            "depth_contrast": round(float(self.depth_contrast), 4),
        }


def border_cut_of(visible: np.ndarray, depth_contrast: float, margin_px: int = 1) -> BorderCut:
    """The borders that `visible` touches (within `margin_px`) and the direction to move.

    Parameters
    ----------
    visible : ndarray of bool, shape (H, W)
    depth_contrast : float
    margin_px : int
        Width of the band along the border that counts as touching it.
    """
    h, w = visible.shape
    m = max(1, margin_px)
    touched = {
        "left": visible[:, :m].any(), "right": visible[:, w - m:].any(),
        "top": visible[:m, :].any(), "bottom": visible[h - m:, :].any(),
    }
    edges = tuple(e for e in ("left", "right", "top", "bottom") if touched[e])
    dx = sum(BORDER_DIRECTIONS[e][0] for e in edges)
    dy = sum(BORDER_DIRECTIONS[e][1] for e in edges)
    norm = float(np.hypot(dx, dy))
    direction = (dx / norm, dy / norm) if norm > 0 else (0.0, 0.0)
    return BorderCut(edges, visible, direction, float(depth_contrast))


#: Openings are ranked on masks of at most this many pixels on their longer
#: side: the ranking compares sizes (a pixel of 128 is under 1 % of the
#: opening), and the search costs about the square of the side.
RANKING_MAX_SIDE_PX = 128


def vehicle_fit(opening: np.ndarray) -> float:
    """Major semi-axis (pixels) of the largest vehicle ellipse inside `opening`, tilt-penalised; 0 if empty."""
    if not opening.any():
        return 0.0
    return largest_inscribed_ellipse(opening, max_side_px=RANKING_MAX_SIDE_PX).score


def rank_openings(openings: Sequence[np.ndarray]) -> tuple[list[int], list[float | None]]:
    """Order of `openings`, best vehicle fit first, and each one's :func:`vehicle_fit`.

    Ties keep the given order (the candidate search's own ranking). A single
    opening needs no ranking: its fit is None (not computed, it costs about
    as much as the flow of one frame).
    """
    if len(openings) <= 1:
        return list(range(len(openings))), [None] * len(openings)
    fits = [vehicle_fit(o) for o in openings]
    order = sorted(range(len(openings)), key=lambda k: -fits[k])
    return order, fits
