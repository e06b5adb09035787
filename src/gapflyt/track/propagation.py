"""Label sets propagated from the reference frame, and what is measured on them.

Each label set (F or B) is kept as its reference mask, its corners in the
current frame and one similarity ``p -> s p + t`` (scale and translation, no
rotation: the FOE model of Algorithm 1) that maps the reference frame to the
current one. Masks are produced only when asked for, by warping the
reference mask once with that similarity, so nearest-neighbour rounding
never accumulates. The safe points need no mask at all: a coordinate-wise
median commutes with ``p -> s p + t`` for ``s > 0``, so the median of the
propagated opening is the reference median mapped by the similarity
(restricted to the part inside the image once the opening outgrows the
frame, see :meth:`OpeningMedian.visible_median`).

References
----------
.. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
   "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
   For Quadrotor Flight", IEEE RA-L 2018, Sec. III-B: Algorithm 1 and the
   safest point (x_s = x_s,F when |F| >= |B|, else x_s,B).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from gapflyt.track.expansion import ExpansionFit, warp_mask

__all__ = [
    "similarity_matrix",
    "PropagatedSet",
    "OpeningMedian",
    "background_partly_occluded",
    "safe_point_set",
]


def similarity_matrix(scale: float, tx: float, ty: float) -> np.ndarray:
    """2x3 forward matrix of ``p -> scale p + (tx, ty)``, px."""
    return np.array([[scale, 0.0, tx], [0.0, scale, ty]])


def _rect_sum(integral: np.ndarray, rect: tuple[int, int, int, int]) -> int:
    """Sum of the image under inclusive bounds ``(x0, x1, y0, y1)`` from its integral image."""
    x0, x1, y0, y1 = rect
    return int(integral[y1 + 1, x1 + 1] - integral[y0, x1 + 1] - integral[y1 + 1, x0]
               + integral[y0, x0])


class PropagatedSet:
    """One label set: reference mask, current corners and similarity to the reference frame.

    Parameters
    ----------
    name : {"foreground", "background"}
    reference_mask : ndarray of bool, shape (H, W)
        The set in the reference frame.
    k : int
        The paper's re-seeding threshold (k_F or k_B).
    max_corners : int
        Corners detected at (re)seeding.

    Attributes
    ----------
    corners : ndarray of float32, shape (N, 2)
        (x, y) px in the current frame.
    n_seeded : int
        Corners found by the last seeding.
    scale, tx, ty : float
        The similarity ``p -> scale p + (tx, ty)`` from the reference frame, px.
    motion : (float, float, float) or None
        The last frame-to-frame model ``(alpha, beta, beta_y)`` that moved the
        set; None until one did, or after a frame it could not be moved.
    """

    def __init__(self, name: str, reference_mask: np.ndarray, k: int, max_corners: int):
        self.name = name
        self.reference_mask = reference_mask
        self.k = k
        self.max_corners = max_corners
        self.corners = np.zeros((0, 2), np.float32)
        self.n_seeded = 0
        # Integral image of the reference mask: visible area in O(1).
        self.integral = cv2.integral(reference_mask.view(np.uint8))
        self.scale = 1.0
        self.tx = 0.0
        self.ty = 0.0
        self.motion: tuple[float, float, float] | None = None

    @property
    def matrix(self) -> np.ndarray:
        """The similarity from the reference frame as a 2x3 matrix."""
        return similarity_matrix(self.scale, self.tx, self.ty)

    @property
    def reset_threshold(self) -> int:
        """Re-seed when no more than this many corners survive a frame."""
        # The paper's k, but never more than half of what the last seeding
        # found: a small image (or a plain wall) may never offer k corners, and
        # re-seeding on every frame would then be pointless work.
        return min(self.k, self.n_seeded // 2)

    def seed(self, corners: np.ndarray) -> None:
        """Start tracking `corners` (float32 (N, 2), px) anew."""
        self.corners = corners
        self.n_seeded = len(corners)

    def apply(self, fit: ExpansionFit) -> None:
        """Move the set by one frame with a usable expansion fit."""
        # p_t = s p_0 + t and p_{t+1} = (1 + alpha) p_t - beta compose to
        # s <- (1 + alpha) s, t <- (1 + alpha) t - beta.
        sigma = 1.0 + fit.alpha
        self.scale *= sigma
        self.tx = sigma * self.tx - fit.beta
        self.ty = sigma * self.ty - fit.beta_y
        self.motion = (fit.alpha, fit.beta, fit.beta_y)

    def predict(self, points: np.ndarray) -> np.ndarray:
        """Where `points` go in the next frame if the last motion repeats (constant velocity)."""
        alpha, beta, beta_y = self.motion
        return (1.0 + alpha) * points - np.array([beta, beta_y], np.float32)

    def contains(self, points: np.ndarray, carrier: "PropagatedSet | None" = None) -> np.ndarray:
        """Which (x, y) points of the current frame lie in the propagated set, bool (N,).

        With `carrier`, the set's reference mask is propagated with the
        carrier's similarity instead of its own.
        """
        c = carrier or self
        h, w = self.reference_mask.shape
        ref = np.rint((points - np.array([c.tx, c.ty])) / c.scale).astype(np.int64)
        inside = (ref[:, 0] >= 0) & (ref[:, 0] < w) & (ref[:, 1] >= 0) & (ref[:, 1] < h)
        out = np.zeros(len(points), bool)
        out[inside] = self.reference_mask[ref[inside, 1], ref[inside, 0]]
        return out

    def map_point(self, p: tuple[float, float]) -> tuple[float, float]:
        """A reference-frame point (x, y) in the current frame, px."""
        return (self.scale * p[0] + self.tx, self.scale * p[1] + self.ty)

    def current_mask(self, carrier: "PropagatedSet | None" = None) -> np.ndarray:
        """The set in the current frame, bool (H, W) (moved by `carrier`'s similarity if given)."""
        return warp_mask(self.reference_mask, (carrier or self).matrix)

    def visible_rect(self) -> tuple[int, int, int, int] | None:
        """The image rectangle mapped back into the reference frame by the similarity.

        Returns inclusive integer bounds ``(x0, x1, y0, y1)`` of the reference
        pixels that land inside the current image, or None if none do.
        """
        h, w = self.reference_mask.shape
        x0 = max(0, math.ceil((-0.5 - self.tx) / self.scale))
        x1 = min(w - 1, math.floor((w - 0.5 - self.tx) / self.scale))
        y0 = max(0, math.ceil((-0.5 - self.ty) / self.scale))
        y1 = min(h - 1, math.floor((h - 0.5 - self.ty) / self.scale))
        return None if x0 > x1 or y0 > y1 else (x0, x1, y0, y1)

    def visible_area(self) -> float:
        """Area of the propagated set inside the current image, px²."""
        rect = self.visible_rect()
        return 0.0 if rect is None else _rect_sum(self.integral, rect) * self.scale**2


class OpeningMedian:
    """Median of the reference opening O and of its part that a similarity keeps in view.

    Parameters
    ----------
    opening : ndarray of bool, shape (H, W)
        O in the reference frame (not empty).

    Attributes
    ----------
    reference_median : (float, float)
        Coordinate-wise median (x, y) of O, px.
    mask : ndarray of bool, shape (H, W)
        O itself.
    """

    def __init__(self, opening: np.ndarray):
        self.mask = opening
        ys, xs = np.nonzero(opening)
        self.reference_median = (float(np.median(xs)), float(np.median(ys)))
        self._bbox = (int(xs.min()), int(xs.max()), int(ys.min()), int(ys.max()))
        # Running counts of O along each axis: the median of O within any
        # axis-aligned rectangle then costs O(H + W).
        o32 = opening.astype(np.int32)
        self._cum_down = np.vstack([np.zeros((1, opening.shape[1]), np.int32), np.cumsum(o32, axis=0)])
        self._cum_right = np.hstack([np.zeros((opening.shape[0], 1), np.int32), np.cumsum(o32, axis=1)])

    def visible_median(self, carrier: PropagatedSet) -> tuple[float, float]:
        """Median of the opening's visible part, propagated by `carrier`'s similarity, px.

        The similarity maps the image rectangle back to an axis-aligned
        rectangle of the reference frame, so the median of the propagated and
        image-clipped opening is the median of the reference opening inside
        that rectangle, mapped forward (the median commutes with ``s p + t``).
        Once the opening outgrows the image this differs from the median of
        the whole opening, and it is the visible part the camera must aim at.
        """
        whole = carrier.map_point(self.reference_median)
        rect = carrier.visible_rect()
        if rect is None:
            return whole  # out of view: whole-set median
        x0, x1, y0, y1 = rect
        bx0, bx1, by0, by1 = self._bbox
        if x0 <= bx0 and x1 >= bx1 and y0 <= by0 and y1 >= by1:
            return whole
        cols = self._cum_down[y1 + 1, x0 : x1 + 1] - self._cum_down[y0, x0 : x1 + 1]
        rows = self._cum_right[y0 : y1 + 1, x1 + 1] - self._cum_right[y0 : y1 + 1, x0]
        n = int(cols.sum())
        if n == 0:
            return whole
        return carrier.map_point((_median_of_counts(cols, x0, n), _median_of_counts(rows, y0, n)))


def _median_of_counts(counts: np.ndarray, start: int, n: int) -> float:
    """Median coordinate of `n` pixels given as per-coordinate `counts` from `start`, px."""
    c = np.cumsum(counts)
    lo = int(np.searchsorted(c, (n - 1) // 2 + 1))
    hi = int(np.searchsorted(c, n // 2 + 1))
    return start + 0.5 * (lo + hi)


def background_partly_occluded(fg: PropagatedSet, bg: PropagatedSet) -> bool:
    """True when the opening has shrunk relative to B (moving away): its rim hides part of B.

    The opening's outline lies on the foreground wall and moves with F.
    """
    return fg.motion is not None and fg.scale < bg.scale


def safe_point_set(
    fg: PropagatedSet, bg: PropagatedSet, fit_fg: ExpansionFit, fit_bg: ExpansionFit
) -> PropagatedSet | None:
    """The label set whose similarity carries the safe point this frame: x_s,F or x_s,B.

    The paper's rule ``x_s = x_s,F if |F| >= |B| else x_s,B``, with the sets'
    areas visible in the current image, among the sets whose own motion was
    fitted this frame (`fit_fg`, `fit_bg`). Returns None when neither was.
    """
    area_fg = fg.visible_area() if fit_fg.usable else 0.0
    area_bg = bg.visible_area() if fit_bg.usable else 0.0
    if background_partly_occluded(fg, bg):
        # Only the part of B inside the opening (which moves with F) is seen.
        area_bg *= (fg.scale / bg.scale) ** 2
    if fit_fg.usable and (area_fg >= area_bg or not fit_bg.usable):
        return fg
    if fit_bg.usable:
        return bg
    return None
