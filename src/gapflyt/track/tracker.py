"""GapTracker: high-speed tracking of a detected gap by label-set propagation.

This is Sec. III-B of GapFlyt with Algorithm 1. After detection, the opening
O of the reference frame gives two label sets (see :mod:`.labelsets`): the
wall ring F and the background core B. Each frame:

1. the Shi–Tomasi corners of F and of B are tracked with pyramidal KLT and a
   forward–backward check (one KLT call for both sets), starting from where
   each set's last frame-to-frame model puts them (constant image velocity),
   so that a pyramid one level shallower suffices; a frame in which that
   loses many corners (a jolt) is tracked again from scratch;
2. the FOE expansion model is fitted to each set separately (F and B lie at
   different depths, so they expand at different rates), robustly, and the
   corners that disagree with their set's model are dropped;
3. each set is propagated with its own model, the opening O with F's model
   (its contour lies on the wall); when a set's model cannot be fitted this
   frame the other set's model stands in;
4. a set whose corners have dwindled to ``<= k`` (k_F = 40, k_B = 20 as in the
   paper) is re-seeded: corners are detected anew inside the set as it is
   propagated to the current frame;
5. the safe point is ``x_s,F`` when the label set F is at least as large as B
   (``|F| >= |B|``, areas of the propagated sets inside the image, as in the
   paper; the set's motion must have been fitted this frame), else ``x_s,B``,
   and is smoothed by a constant-velocity Kalman filter.

Propagation is kept as one similarity per set (scale and translation, no
rotation: the FOE model) that maps the reference frame to the current one.
Masks are produced only when asked for, by warping the reference mask once
with that similarity (so nearest-neighbour rounding never accumulates), and
the safe points need no mask at all: a coordinate-wise median commutes with
``p -> s p + t`` for ``s > 0``, so ``x_s,F`` is the reference median of O
mapped by F's similarity, i.e. exactly the median of the propagated opening
(restricted to its part inside the image once it outgrows the frame, see
``GapTracker._visible_median``). ``x_s,B`` maps the same reference median
with B's similarity (the paper takes the median of B, which in the reference
frame is the median of O up to the erosion).
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field
from functools import cached_property

import cv2
import numpy as np

from gapflyt._shared.validation import as_gray_uint8, as_mask, check_same_shape
from gapflyt.errors import InvalidInputError, NoTextureError
from gapflyt.track.expansion import ExpansionFit, FitStatus, fit_expansion, warp_mask
from gapflyt.track.klt import _detect, _track, default_pyramid_levels, default_window_px
from gapflyt.track.labelsets import label_sets
from gapflyt.track.safepoint import SafePointFilter

__all__ = ["TrackState", "TrackStep", "GapTracker"]


class TrackState(str, enum.Enum):
    """What happened in a tracking step; the value says why in words."""

    INITIALISED = "initialised on the reference frame"
    TRACKING = "tracking"
    RESET_FOREGROUND = "foreground corners re-seeded"
    RESET_BACKGROUND = "background corners re-seeded"
    RESET_BOTH = "foreground and background corners re-seeded"
    FOREGROUND_ONLY = "tracking with the foreground only: no usable background motion"
    BACKGROUND_ONLY = "tracking with the background only: no usable foreground motion"
    NO_EXPANSION = "no expansion between frames: propagated as a translation"
    NO_MOTION = "no motion between frames: sets kept, safe point held"
    LOST = "all corners lost: sets and safe point held from the last good frame"


def _similarity_matrix(scale: float, tx: float, ty: float) -> np.ndarray:
    return np.array([[scale, 0.0, tx], [0.0, scale, ty]])


@dataclass(eq=False)
class TrackStep:
    """Result of :meth:`GapTracker.step` for one frame.

    Attributes
    ----------
    frame_index : int
        0 for the reference frame, then 1, 2, ...
    state : TrackState
        The headline outcome; the flags below carry the details.
    safe_point_raw : (float, float) or None
        This frame's safe-point measurement (x, y), px; None when there is
        none (LOST, NO_MOTION).
    safe_point_filtered : (float, float) or None
        Kalman-smoothed safe point, px.
    safe_point_stale : bool
        True when `safe_point_filtered` was not updated this frame (it is the
        last good value, not extrapolated).
    safe_point_source : {"foreground", "background", None}
        Which label set gave `safe_point_raw`.
    corners_foreground, corners_background : ndarray of float32, shape (N, 2)
        Corners (x, y) of F and B to be tracked into the next frame (after any
        re-seeding).
    n_foreground_tracked, n_background_tracked : int
        Corners that survived KLT, the forward–backward check and the fit
        this frame (before re-seeding); these are compared with k_F, k_B.
    reset_foreground, reset_background : bool
        Whether the set was re-seeded this frame.
    fit_foreground, fit_background : ExpansionFit or None
        This frame's expansion fits (None on the reference frame).
    foreground_motion_from, background_motion_from : {"foreground", "background", None}
        Whose model moved the set this frame (the other set's model stands in
        when a set's own fit is unusable; None: not moved).
    foreground_matrix, background_matrix, opening_matrix : ndarray, shape (2, 3)
        Similarities from the reference frame to this frame.
    filter_rejected : bool
        The Kalman gate rejected this frame's measurement as a jump.
    time_ms : float
        Wall time of the step, ms (masks are computed lazily, not included).
    """

    frame_index: int
    state: TrackState
    safe_point_raw: tuple[float, float] | None
    safe_point_filtered: tuple[float, float] | None
    safe_point_stale: bool
    safe_point_source: str | None
    corners_foreground: np.ndarray
    corners_background: np.ndarray
    n_foreground_tracked: int
    n_background_tracked: int
    reset_foreground: bool
    reset_background: bool
    fit_foreground: ExpansionFit | None
    fit_background: ExpansionFit | None
    foreground_motion_from: str | None
    background_motion_from: str | None
    foreground_matrix: np.ndarray
    background_matrix: np.ndarray
    opening_matrix: np.ndarray
    filter_rejected: bool = False
    time_ms: float = 0.0
    _reference_foreground: np.ndarray = field(default=None, repr=False)
    _reference_background: np.ndarray = field(default=None, repr=False)
    _reference_opening: np.ndarray = field(default=None, repr=False)

    @property
    def n_foreground(self) -> int:
        """Number of F corners carried into the next frame."""
        return len(self.corners_foreground)

    @property
    def n_background(self) -> int:
        """Number of B corners carried into the next frame."""
        return len(self.corners_background)

    @cached_property
    def foreground(self) -> np.ndarray:
        """Propagated F, bool (H, W) (computed on first access)."""
        return warp_mask(self._reference_foreground, self.foreground_matrix)

    @cached_property
    def background(self) -> np.ndarray:
        """Propagated B, bool (H, W) (computed on first access)."""
        return warp_mask(self._reference_background, self.background_matrix)

    @cached_property
    def opening(self) -> np.ndarray:
        """Propagated opening O, bool (H, W) (computed on first access)."""
        return warp_mask(self._reference_opening, self.opening_matrix)

    @property
    def message(self) -> str:
        """The state in words, with the fits' reasons when they failed."""
        parts = [self.state.value]
        for name, fit in (("foreground", self.fit_foreground), ("background", self.fit_background)):
            if fit is not None and fit.degenerate:
                parts.append(f"{name}: {fit.reason}")
        return "; ".join(parts)


class _LabelSet:
    """Mutable per-set state: reference mask, corners, similarity to the reference."""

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
        # The last frame-to-frame model (alpha, beta, beta_y) that moved the
        # set; None until one did, or after a frame it could not be moved.
        self.motion: tuple[float, float, float] | None = None

    @property
    def matrix(self) -> np.ndarray:
        return _similarity_matrix(self.scale, self.tx, self.ty)

    @property
    def reset_threshold(self) -> int:
        # The paper's k, but never more than half of what the last seeding
        # found: a small image (or a plain wall) may never offer k corners, and
        # re-seeding on every frame would then be pointless work.
        return min(self.k, self.n_seeded // 2)

    def seed(self, corners: np.ndarray) -> None:
        self.corners = corners
        self.n_seeded = len(corners)

    def apply(self, fit: ExpansionFit) -> None:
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

    def contains(self, points: np.ndarray, carrier: "_LabelSet | None" = None) -> np.ndarray:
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
        return (self.scale * p[0] + self.tx, self.scale * p[1] + self.ty)

    def current_mask(self, carrier: "_LabelSet | None" = None) -> np.ndarray:
        return warp_mask(self.reference_mask, (carrier or self).matrix)


class GapTracker:
    """Track a detected gap through a sequence of frames (GapFlyt Sec. III-B).

    Parameters
    ----------
    reference_image : array_like, shape (H, W) or (H, W, 3)
        The frame in which the opening was detected (gray or RGB).
    opening : array_like of bool, shape (H, W)
        The detected opening O in that frame.
    k_foreground, k_background : int
        Re-seed a set's corners when no more than this many survive a frame
        (the paper's k_F = 40, k_B = 20). When the last seeding found fewer
        than 2k corners (small images), the threshold is half of what it
        found instead, so that a set is not re-seeded on every frame.
    max_corners_foreground, max_corners_background : int
        Corners detected per set at (re)seeding; must exceed the k's.
    fps : float
        Frame rate, used as the default time step of the Kalman filter.
    outer_radius_px, inner_radius_px, core_radius_px : float, optional
        Radii of the label-set kernels, px; see :func:`~.labelsets.label_sets`.
    window_px, pyramid_levels : int, optional
        KLT window and pyramid depth; default from the image size.
    predicted_pyramid_levels : int, optional
        Pyramid depth used when the corners' positions are predicted from the
        previous frame's motion (constant image velocity of each set's
        expansion model). The pyramid then only bridges the prediction's
        error, so fewer levels do, which roughly halves the cost of KLT.
        Default ``pyramid_levels - 1`` (at least 0). When fewer than
        ``PREDICTION_MIN_KEPT`` of the corners survive such a pass, the frame
        is tracked again from scratch with `pyramid_levels`.
    fb_max_error_px : float
        Forward–backward error bound of KLT, px.
    fb_mode : {"seeded", "independent"}
        Backward pass of the check; see :func:`~.klt.track_corners`.
    min_distance_px : float, optional
        Least distance between detected corners, px; default from each set's area.
    corner_quality : float
        Shi–Tomasi quality level (relative to the strongest corner).
    safe_point_filter : SafePointFilter, optional
        Filter to use; default one with noise levels scaled to the image
        diagonal (measurement std 0.4 %, acceleration std 50 % per s²).
    num_threads : int or None
        OpenCV threads during :meth:`step` (restored afterwards). Default 1:
        a frame's work (two KLT passes over ~200 corners) is too small to pay
        for waking OpenCV's thread pool; on 2 shared cores 1 thread took
        1.6 ms per step at 384x576 where 2 took 2.2 ms. None leaves OpenCV's
        setting alone.

    Attributes
    ----------
    shape : (int, int)
        (H, W) of the frames.
    label_sets : LabelSets
        F and B of the reference frame.
    reference_safe_point : (float, float)
        Median of the reference opening, px.
    last_step : TrackStep
        The most recent result (the reference frame's before any step).
    frame_index : int

    Raises
    ------
    InvalidInputError
        For malformed or empty inputs, sizes that differ, or inconsistent
        parameters.
    NoTextureError
        If neither label set has enough corners in the reference image.

    Notes
    -----
    The state between frames is: the previous gray frame, each set's corners
    and its similarity to the reference frame, and the Kalman filter.
    """

    #: Fewest corners with which a set's expansion is fitted at all.
    MIN_FIT_POINTS = 3
    #: Fraction of the corners a predicted KLT pass must keep; below it the
    #: prediction is taken as wrong (a jolt) and the frame tracked from scratch.
    PREDICTION_MIN_KEPT = 0.6
    #: KLT iterations per pyramid level, from scratch and from a prediction
    #: (which starts within about a pixel, so LK converges in a few steps).
    KLT_ITERATIONS = 10
    PREDICTED_KLT_ITERATIONS = 5

    def __init__(
        self,
        reference_image,
        opening,
        k_foreground: int = 40,
        k_background: int = 20,
        max_corners_foreground: int = 80,
        max_corners_background: int = 60,
        fps: float = 30.0,
        *,
        outer_radius_px: float | None = None,
        inner_radius_px: float | None = None,
        core_radius_px: float | None = None,
        window_px: int | None = None,
        pyramid_levels: int | None = None,
        predicted_pyramid_levels: int | None = None,
        fb_max_error_px: float = 1.0,
        fb_mode: str = "independent",
        min_distance_px: float | None = None,
        corner_quality: float = 0.01,
        safe_point_filter: SafePointFilter | None = None,
        num_threads: int | None = 1,
    ) -> None:
        gray = as_gray_uint8(reference_image, "reference_image")
        o = as_mask(opening, "opening", shape=gray.shape)
        for name, k, m in (
            ("foreground", k_foreground, max_corners_foreground),
            ("background", k_background, max_corners_background),
        ):
            if int(k) < 0:
                raise InvalidInputError(f"k_{name} must be >= 0, got {k}")
            if int(m) <= int(k):
                raise InvalidInputError(
                    f"max_corners_{name} ({m}) must exceed k_{name} ({k}), otherwise the "
                    f"{name} would be re-seeded on every frame"
                )
        if not (np.isfinite(fps) and fps > 0):
            raise InvalidInputError(f"fps must be a positive number, got {fps}")
        if not 0 < corner_quality < 1:
            raise InvalidInputError(f"corner_quality must lie in (0, 1), got {corner_quality}")
        if not fb_max_error_px > 0:
            raise InvalidInputError(f"fb_max_error_px must be > 0, got {fb_max_error_px}")

        self.shape = gray.shape
        self.label_sets = label_sets(o, outer_radius_px, inner_radius_px, core_radius_px)
        self.fps = float(fps)
        self.window_px = default_window_px(self.shape) if window_px is None else int(window_px)
        if self.window_px < 3:
            raise InvalidInputError(f"window_px must be >= 3, got {window_px}")
        self.pyramid_levels = (
            default_pyramid_levels(self.shape, self.window_px)
            if pyramid_levels is None else int(pyramid_levels)
        )
        if self.pyramid_levels < 0:
            raise InvalidInputError(f"pyramid_levels must be >= 0, got {pyramid_levels}")
        self.predicted_pyramid_levels = (
            max(0, self.pyramid_levels - 1)
            if predicted_pyramid_levels is None else int(predicted_pyramid_levels)
        )
        if self.predicted_pyramid_levels < 0:
            raise InvalidInputError(
                f"predicted_pyramid_levels must be >= 0, got {predicted_pyramid_levels}"
            )
        if num_threads is not None and int(num_threads) < 1:
            raise InvalidInputError(f"num_threads must be >= 1 or None, got {num_threads}")
        self.num_threads = None if num_threads is None else int(num_threads)
        self.fb_max_error_px = float(fb_max_error_px)
        if fb_mode not in ("seeded", "independent"):
            raise InvalidInputError(f'fb_mode must be "seeded" or "independent", got {fb_mode!r}')
        self.fb_mode = fb_mode
        self.min_distance_px = min_distance_px
        self.corner_quality = float(corner_quality)
        diag = math.hypot(*self.shape)
        self.filter = safe_point_filter or SafePointFilter(
            measurement_std_px=max(0.5, 0.004 * diag),
            acceleration_std_px_s2=0.5 * diag,
            initial_velocity_std_px_s=0.2 * diag,
        )

        self._opening = o
        self._rng = np.random.default_rng(0)  # LMedS sampling, reproducible per tracker
        self._fg = _LabelSet("foreground", self.label_sets.foreground, int(k_foreground),
                             int(max_corners_foreground))
        self._bg = _LabelSet("background", self.label_sets.background, int(k_background),
                             int(max_corners_background))
        ys, xs = np.nonzero(o)
        self.reference_safe_point = (float(np.median(xs)), float(np.median(ys)))
        self._opening_bbox = (int(xs.min()), int(xs.max()), int(ys.min()), int(ys.max()))
        # Running counts of O along each axis: the median of O within any
        # axis-aligned rectangle then costs O(H + W) (see _visible_median).
        o32 = o.astype(np.int32)
        self._cum_down = np.vstack([np.zeros((1, o.shape[1]), np.int32), np.cumsum(o32, axis=0)])
        self._cum_right = np.hstack([np.zeros((o.shape[0], 1), np.int32), np.cumsum(o32, axis=1)])
        self._start(gray)
        if max(len(self._fg.corners), len(self._bg.corners)) < self.MIN_FIT_POINTS:
            raise NoTextureError(
                f"the reference image has too little texture to track the gap: "
                f"{len(self._fg.corners)} corners on the wall around the opening and "
                f"{len(self._bg.corners)} inside it (at least {self.MIN_FIT_POINTS} are needed in one)"
            )
        self._prev = gray
        self._dt_pending = 0.0
        self.frame_index = 0
        upd = self.filter.update(self.reference_safe_point, 1.0 / self.fps)
        self.last_step = self._make_step(
            TrackState.INITIALISED, self.reference_safe_point, upd.position, False,
            "foreground" if self._fg.reference_mask.sum() >= self._bg.reference_mask.sum()
            else "background",
            len(self._fg.corners), len(self._bg.corners), False, False, None, None, None, None,
            0.0,
        )

    # ------------------------------------------------------------------ helpers
    def _seed(self, gray: np.ndarray, mask: np.ndarray, max_corners: int) -> np.ndarray:
        return _detect(gray, mask, max_corners, self.min_distance_px, self.corner_quality, None)

    # The three steps below are where the correspondences come from; a
    # subclass that matches features instead of tracking corners
    # (:class:`~.matching.FeatureMatchTracker`) overrides them and keeps the
    # fit, propagation, safe point and filter.
    def _start(self, gray: np.ndarray) -> None:
        """Find the first corners of F and B in the reference frame."""
        for s in (self._fg, self._bg):
            s.seed(self._seed(gray, s.reference_mask, s.max_corners))

    def _correspond(self, gray: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Point pairs (previous frame, this frame) per label set, by KLT on both sets at once."""
        fg, bg = self._fg, self._bg
        n_f = len(fg.corners)
        both = np.concatenate([fg.corners, bg.corners])
        if len(both) and fg.motion is not None and bg.motion is not None:
            guess = np.concatenate([fg.predict(fg.corners), bg.predict(bg.corners)])
            p0, p1, keep = _track(self._prev, gray, both, self.window_px,
                                  self.predicted_pyramid_levels, self.fb_max_error_px,
                                  self.PREDICTED_KLT_ITERATIONS, self.fb_mode, guess)
            if np.count_nonzero(keep) < self.PREDICTION_MIN_KEPT * len(both):
                p0, p1, keep = _track(self._prev, gray, both, self.window_px, self.pyramid_levels,
                                      self.fb_max_error_px, self.KLT_ITERATIONS, self.fb_mode)
        else:
            p0, p1, keep = _track(self._prev, gray, both, self.window_px, self.pyramid_levels,
                                  self.fb_max_error_px, self.KLT_ITERATIONS, self.fb_mode)
        n_f_kept = int(np.count_nonzero(keep[:n_f]))
        return {
            "foreground": (p0[:n_f_kept], p1[:n_f_kept]),
            "background": (p0[n_f_kept:], p1[n_f_kept:]),
        }

    def _reseed(self, gray: np.ndarray) -> dict[str, bool]:
        """Re-seed sets that have dwindled to k corners or fewer; which were re-seeded."""
        resets = {}
        for s in (self._fg, self._bg):
            resets[s.name] = len(s.corners) <= s.reset_threshold
            if resets[s.name]:
                mask = s.current_mask()
                if s is self._bg and self._fg.motion is not None:
                    mask &= s.current_mask(carrier=self._fg)  # only where the opening shows it
                s.seed(self._seed(gray, mask, s.max_corners))
        return resets

    def _drop_occluded_background(self) -> None:
        """Forget corners of B that the opening, which moves with F, no longer shows.

        B is the background seen through the opening, propagated with the
        background's motion; the opening's outline lies on the foreground
        wall and moves with F. Approaching, the opening grows faster than the
        background behind it and B stays inside; moving away (a back-off,
        or drift), the foreground wall occludes B's outer part, and corners
        tracked there would slide along the occluding edge.
        """
        bg = self._bg
        if len(bg.corners) and self._background_partly_occluded():
            bg.corners = bg.corners[bg.contains(bg.corners, carrier=self._fg)]

    def _background_partly_occluded(self) -> bool:
        """True when the opening has shrunk relative to B (moving away): its rim hides part of B."""
        return self._fg.motion is not None and self._fg.scale < self._bg.scale

    def _make_step(self, state, raw, filtered, stale, source, n_fg, n_bg, reset_fg, reset_bg,
                   fit_fg, fit_bg, fg_from, bg_from, t_ms, rejected=False) -> TrackStep:
        return TrackStep(
            frame_index=self.frame_index, state=state, safe_point_raw=raw,
            safe_point_filtered=filtered, safe_point_stale=stale, safe_point_source=source,
            corners_foreground=self._fg.corners.copy(), corners_background=self._bg.corners.copy(),
            n_foreground_tracked=n_fg, n_background_tracked=n_bg,
            reset_foreground=reset_fg, reset_background=reset_bg,
            fit_foreground=fit_fg, fit_background=fit_bg,
            foreground_motion_from=fg_from, background_motion_from=bg_from,
            foreground_matrix=self._fg.matrix, background_matrix=self._bg.matrix,
            opening_matrix=self._fg.matrix, filter_rejected=rejected, time_ms=t_ms,
            _reference_foreground=self._fg.reference_mask,
            _reference_background=self._bg.reference_mask,
            _reference_opening=self._opening,
        )

    def _visible_rect(self, s: _LabelSet) -> tuple[int, int, int, int] | None:
        """The image rectangle mapped back into the reference frame by `s`'s similarity.

        Returns inclusive integer bounds ``(x0, x1, y0, y1)`` of the reference
        pixels that land inside the current image, or None if none do.
        """
        h, w = self.shape
        x0 = max(0, math.ceil((-0.5 - s.tx) / s.scale))
        x1 = min(w - 1, math.floor((w - 0.5 - s.tx) / s.scale))
        y0 = max(0, math.ceil((-0.5 - s.ty) / s.scale))
        y1 = min(h - 1, math.floor((h - 0.5 - s.ty) / s.scale))
        return None if x0 > x1 or y0 > y1 else (x0, x1, y0, y1)

    @staticmethod
    def _area(integral: np.ndarray, rect) -> int:
        x0, x1, y0, y1 = rect
        return int(integral[y1 + 1, x1 + 1] - integral[y0, x1 + 1] - integral[y1 + 1, x0]
                   + integral[y0, x0])

    def _visible_area(self, s: _LabelSet) -> float:
        """Area of the propagated label set inside the current image, px²."""
        rect = self._visible_rect(s)
        return 0.0 if rect is None else self._area(s.integral, rect) * s.scale**2

    def _visible_median(self, s: _LabelSet) -> tuple[float, float]:
        """Median of the propagated opening's visible part, mapped into the current frame.

        The similarity maps the image rectangle back to an axis-aligned
        rectangle of the reference frame, so the median of the propagated and
        image-clipped opening is the median of the reference opening inside
        that rectangle, mapped forward (the median commutes with ``s p + t``).
        Once the opening outgrows the image this differs from the median of
        the whole opening, and it is the visible part the camera must aim at.
        """
        rect = self._visible_rect(s)
        bx0, bx1, by0, by1 = self._opening_bbox
        if rect is None:
            return s.map_point(self.reference_safe_point)  # out of view: whole-set median
        x0, x1, y0, y1 = rect
        if x0 <= bx0 and x1 >= bx1 and y0 <= by0 and y1 >= by1:
            return s.map_point(self.reference_safe_point)
        cols = self._cum_down[y1 + 1, x0 : x1 + 1] - self._cum_down[y0, x0 : x1 + 1]
        rows = self._cum_right[y0 : y1 + 1, x1 + 1] - self._cum_right[y0 : y1 + 1, x0]
        n = int(cols.sum())
        if n == 0:
            return s.map_point(self.reference_safe_point)

        def median_of(counts: np.ndarray, start: int) -> float:
            c = np.cumsum(counts)
            lo = int(np.searchsorted(c, (n - 1) // 2 + 1))
            hi = int(np.searchsorted(c, n // 2 + 1))
            return start + 0.5 * (lo + hi)

        return s.map_point((median_of(cols, x0), median_of(rows, y0)))

    def _fit(self, p0: np.ndarray, p1: np.ndarray) -> ExpansionFit:
        return fit_expansion(p0, p1, min_points=self.MIN_FIT_POINTS, rng=self._rng)

    # --------------------------------------------------------------------- step
    def step(self, image, dt: float | None = None) -> TrackStep:
        """Track the gap into the next frame.

        Parameters
        ----------
        image : array_like, shape (H, W) or (H, W, 3)
            The next frame, same size as the reference frame.
        dt : float, optional
            Seconds since the previous frame; default ``1 / fps``.

        Returns
        -------
        TrackStep

        Raises
        ------
        InvalidInputError
            If the frame is malformed or its size differs from the reference.
        """
        if self.num_threads is None:
            return self._step(image, dt)
        threads_before = cv2.getNumThreads()
        cv2.setNumThreads(self.num_threads)
        try:
            return self._step(image, dt)
        finally:
            cv2.setNumThreads(threads_before)

    def _step(self, image, dt: float | None) -> TrackStep:
        t0 = time.perf_counter()
        gray = as_gray_uint8(image, "image")
        check_same_shape([self._prev, gray], ["reference_image", "image"])
        dt = 1.0 / self.fps if dt is None else float(dt)
        if not (np.isfinite(dt) and dt > 0):
            raise InvalidInputError(f"dt must be a positive number of seconds, got {dt}")
        self.frame_index += 1
        fg, bg = self._fg, self._bg

        # 1. Correspondences of both sets (one KLT call).
        tracked = self._correspond(gray)

        # 2. One expansion fit per set; drop corners that disagree with it.
        fits: dict[str, ExpansionFit] = {}
        for s in (fg, bg):
            q0, q1 = tracked[s.name]
            fit = self._fit(q0, q1)
            fits[s.name] = fit
            s.corners = q1[fit.inliers] if fit.usable else q1
        fit_fg, fit_bg = fits["foreground"], fits["background"]
        n_fg, n_bg = len(fg.corners), len(bg.corners)

        # 3. Propagate each set with its own model, or the other's as a stand-in.
        motion_from: dict[str, str | None] = {}
        for s, other in ((fg, bg), (bg, fg)):
            if fits[s.name].usable:
                s.apply(fits[s.name])
                motion_from[s.name] = s.name
            elif fits[other.name].usable:
                s.apply(fits[other.name])
                motion_from[s.name] = other.name
            else:
                motion_from[s.name] = None
                s.motion = None  # nothing to extrapolate from next frame

        # 4. Re-seed sets that have dwindled to k corners or fewer.
        self._drop_occluded_background()
        resets = self._reseed(gray)
        self._prev = gray

        # 5. Safe point from the larger label set (visible area, the paper's
        #    |F| >= |B|) among those whose motion was fitted; then the filter.
        usable_fg = fit_fg.usable
        usable_bg = fit_bg.usable
        area_fg = self._visible_area(fg) if usable_fg else 0.0
        area_bg = self._visible_area(bg) if usable_bg else 0.0
        if self._background_partly_occluded():
            # Only the part of B inside the opening (which moves with F) is seen.
            area_bg *= (fg.scale / bg.scale) ** 2
        if usable_fg and (area_fg >= area_bg or not usable_bg):
            primary, source, fit = fg, "foreground", fit_fg
        elif usable_bg:
            primary, source, fit = bg, "background", fit_bg
        else:
            primary, source, fit = None, None, None

        if primary is None:
            state = TrackState.LOST
        elif fit.status is FitStatus.NO_MOTION:
            state = TrackState.NO_MOTION
        elif resets["foreground"] and resets["background"]:
            state = TrackState.RESET_BOTH
        elif resets["foreground"]:
            state = TrackState.RESET_FOREGROUND
        elif resets["background"]:
            state = TrackState.RESET_BACKGROUND
        elif not usable_bg:
            state = TrackState.FOREGROUND_ONLY
        elif not usable_fg:
            state = TrackState.BACKGROUND_ONLY
        elif fit.status is FitStatus.NO_EXPANSION:
            state = TrackState.NO_EXPANSION
        else:
            state = TrackState.TRACKING

        self._dt_pending += dt
        raw = None
        rejected = False
        if primary is not None and fit.status is not FitStatus.NO_MOTION:
            raw = self._visible_median(primary)
            upd = self.filter.update(raw, self._dt_pending)
            self._dt_pending = 0.0
            filtered, stale, rejected = upd.position, False, upd.rejected
        else:
            filtered, stale = self.last_step.safe_point_filtered, True

        t_ms = (time.perf_counter() - t0) * 1e3
        step = self._make_step(
            state, raw, filtered, stale, source, n_fg, n_bg, resets["foreground"],
            resets["background"], fit_fg, fit_bg, motion_from["foreground"],
            motion_from["background"], t_ms, rejected,
        )
        self.last_step = step
        return step
