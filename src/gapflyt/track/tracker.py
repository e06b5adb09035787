"""GapTracker: high-speed tracking of a detected gap by label-set propagation.

This is Sec. III-B of GapFlyt with Algorithm 1. After detection, the opening
O of the reference frame gives two label sets (see :mod:`.labelsets`): the
wall ring F and the background core B. Each frame:

1. the Shi–Tomasi corners of F and of B are tracked with pyramidal KLT and a
   forward–backward check (one KLT call for both sets, see :mod:`.corners`);
2. the FOE expansion model is fitted to each set separately (F and B lie at
   different depths, so they expand at different rates), robustly, and the
   corners that disagree with their set's model are dropped;
3. each set is propagated with its own model, the opening O with F's model
   (its contour lies on the wall); when a set's model cannot be fitted this
   frame the other set's model stands in (see :mod:`.propagation`);
4. a set whose corners have dwindled to ``<= k`` (k_F = 40, k_B = 20 as in the
   paper) is re-seeded: corners are detected anew inside the set as it is
   propagated to the current frame;
5. the safe point is ``x_s,F`` when the label set F is at least as large as B
   (``|F| >= |B|``, areas of the propagated sets inside the image, as in the
   paper; the set's motion must have been fitted this frame), else ``x_s,B``,
   and is smoothed by a constant-velocity Kalman filter.

``x_s,F`` is the median of the propagated opening (of its part inside the
image once it outgrows the frame). ``x_s,B`` maps the same reference median
with B's similarity (the paper takes the median of B, which in the
reference frame is the median of O up to the erosion).

References
----------
.. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
   "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
   For Quadrotor Flight", IEEE RA-L 2018, Sec. III-B, Algorithm 1.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from gapflyt._shared.validation import as_gray_uint8, as_mask, check_real, check_same_shape
from gapflyt.constants import CAMERA_FRAME_RATE_HZ
from gapflyt.errors import InvalidInputError, NoTextureError
from gapflyt.track.corners import drop_occluded_background, klt_correspondences, reseed_dwindled_sets
from gapflyt.track.expansion import ExpansionFit, FitStatus, fit_expansion
from gapflyt.track.klt import _detect
from gapflyt.track.labelsets import label_sets
from gapflyt.track.params import TrackerParams
from gapflyt.track.propagation import OpeningMedian, PropagatedSet, safe_point_set
from gapflyt.track.safepoint import SafePointFilter
from gapflyt.track.step import TrackState, TrackStep, classify_step

__all__ = ["TrackState", "TrackStep", "GapTracker", "default_safe_point_filter"]

#: Fewest corners with which a set's expansion is fitted at all.
MIN_FIT_POINTS = 3


def default_safe_point_filter(shape: tuple[int, int]) -> SafePointFilter:
    """The tracker's Kalman filter for frames of `shape` (H, W), noise scaled to the diagonal.

    Measurement std 0.4 % of the diagonal (at least 0.5 px), acceleration std
    50 % of it per s², initial velocity std 20 % of it per s.
    """
    diag = math.hypot(*shape)
    return SafePointFilter(
        measurement_std_px=max(0.5, 0.004 * diag),
        acceleration_std_px_s2=0.5 * diag,
        initial_velocity_std_px_s=0.2 * diag,
    )


class _SmoothedSafePoint:
    """The Kalman filter fed at the frames that measure the safe point, held in between.

    Frames without a measurement (LOST, NO_MOTION) keep the last filtered
    value; their time is added to the next measurement's time step.
    """

    def __init__(self, kalman: SafePointFilter, first: tuple[float, float], dt: float):
        self.kalman = kalman
        self.position = kalman.update(first, dt).position
        self._dt_pending = 0.0

    def advance(self, raw: tuple[float, float] | None, dt: float) -> dict:
        """The step's safe-point fields after `dt` seconds with measurement `raw` (px or None)."""
        self._dt_pending += dt
        if raw is None:
            return {"safe_point_filtered": self.position, "safe_point_stale": True}
        update = self.kalman.update(raw, self._dt_pending)
        self._dt_pending = 0.0
        self.position = update.position
        return {"safe_point_raw": raw, "safe_point_filtered": update.position,
                "filter_rejected": update.rejected}


class GapTracker:
    """Track a detected gap through a sequence of frames (GapFlyt Sec. III-B).

    Parameters
    ----------
    reference_image : array_like, shape (H, W) or (H, W, 3)
        The frame in which the opening was detected (gray or RGB).
    opening : array_like of bool, shape (H, W)
        The detected opening O in that frame.
    params : TrackerParams, optional
        Thresholds, label-set radii, corner detection and KLT options;
        default ``TrackerParams()`` (the paper's k_F = 40, k_B = 20).
    fps : float
        Frame rate, Hz (> 0): the default time step of :meth:`step`.
    safe_point_filter : SafePointFilter, optional
        Filter to use; default :func:`default_safe_point_filter` for the
        image size.

    Attributes
    ----------
    params : TrackerParams
    klt : KltSettings
        The KLT options resolved for the image size.
    shape : (int, int)
        (H, W) of the frames.
    label_sets : LabelSets
        F and B of the reference frame.
    reference_safe_point : (float, float)
        Median of the reference opening, px.
    filter : SafePointFilter
    last_step : TrackStep
        The most recent result (the reference frame's before any step).
    frame_index : int

    Raises
    ------
    InvalidInputError
        For malformed or empty inputs, sizes that differ, or a `params` that
        is not a :class:`TrackerParams`.
    NoTextureError
        If neither label set has enough corners in the reference image.

    Notes
    -----
    The state between frames is: the previous gray frame, each set's corners
    and its similarity to the reference frame, and the Kalman filter.
    Subclasses that find correspondences another way (feature matching,
    :class:`~.matching.FeatureMatchTracker`) override :meth:`_start`,
    :meth:`_correspond` and :meth:`_reseed` and keep the rest.
    """

    def __init__(
        self,
        reference_image,
        opening,
        params: TrackerParams | None = None,
        *,
        fps: float = CAMERA_FRAME_RATE_HZ,
        safe_point_filter: SafePointFilter | None = None,
    ) -> None:
        params = TrackerParams() if params is None else params
        if not isinstance(params, TrackerParams):
            raise InvalidInputError(f"params must be a TrackerParams, got {type(params).__name__}")
        gray = as_gray_uint8(reference_image, "reference_image")
        o = as_mask(opening, "opening", shape=gray.shape)
        self.params = params
        self.fps = check_real(fps, "fps", 0.0, low_open=True)
        self.shape = gray.shape
        self.label_sets = label_sets(o, params.outer_radius_px, params.inner_radius_px,
                                     params.core_radius_px)
        self.klt = params.klt_for(self.shape)
        self.filter = default_safe_point_filter(self.shape) if safe_point_filter is None else safe_point_filter
        self._rng = np.random.default_rng(0)  # LMedS sampling, reproducible per tracker
        self._fg = PropagatedSet("foreground", self.label_sets.foreground, params.k_foreground,
                                 params.max_corners_foreground)
        self._bg = PropagatedSet("background", self.label_sets.background, params.k_background,
                                 params.max_corners_background)
        self._opening = OpeningMedian(o)
        self.reference_safe_point = self._opening.reference_median
        self._start(gray)
        self._require_texture()
        self._prev = gray
        self.frame_index = 0
        self._safe_point = _SmoothedSafePoint(self.filter, self.reference_safe_point, 1.0 / self.fps)
        larger = self._fg if self._fg.reference_mask.sum() >= self._bg.reference_mask.sum() else self._bg
        self.last_step = self._make_step(
            TrackState.INITIALISED, safe_point_raw=self.reference_safe_point,
            safe_point_filtered=self._safe_point.position, safe_point_source=larger.name,
            n_foreground_tracked=len(self._fg.corners), n_background_tracked=len(self._bg.corners),
        )

    def _require_texture(self) -> None:
        n_fg, n_bg = len(self._fg.corners), len(self._bg.corners)
        if max(n_fg, n_bg) < MIN_FIT_POINTS:
            raise NoTextureError(
                f"the reference image has too little texture to track the gap: "
                f"{n_fg} corners on the wall around the opening and "
                f"{n_bg} inside it (at least {MIN_FIT_POINTS} are needed in one)"
            )

    # -------------------------------------------- where correspondences come from
    def _seed(self, gray: np.ndarray, mask: np.ndarray, max_corners: int) -> np.ndarray:
        return _detect(gray, mask, max_corners, self.params.min_distance_px,
                       self.params.corner_quality, None)

    def _start(self, gray: np.ndarray) -> None:
        """Find the first corners of F and B in the reference frame."""
        for s in (self._fg, self._bg):
            s.seed(self._seed(gray, s.reference_mask, s.max_corners))

    def _correspond(self, gray: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Point pairs (previous frame, this frame) per label set, by KLT on both sets at once."""
        return klt_correspondences(self._prev, gray, self._fg, self._bg, self.klt)

    def _reseed(self, gray: np.ndarray) -> dict[str, bool]:
        """Re-seed sets that have dwindled to k corners or fewer; which were re-seeded."""
        return reseed_dwindled_sets(gray, self._fg, self._bg, self._seed)

    # ----------------------------------------------------------------------- step
    def step(self, image, dt: float | None = None) -> TrackStep:
        """Track the gap into the next frame.

        Parameters
        ----------
        image : array_like, shape (H, W) or (H, W, 3)
            The next frame, same size as the reference frame.
        dt : float, optional
            Seconds since the previous frame (> 0); default ``1 / fps``.

        Returns
        -------
        TrackStep

        Raises
        ------
        InvalidInputError
            If the frame is malformed, its size differs from the reference,
            or `dt` is not a positive number.
        """
        threads = self.params.num_threads
        if threads is None:
            return self._step(image, dt)
        threads_before = cv2.getNumThreads()
        cv2.setNumThreads(threads)
        try:
            return self._step(image, dt)
        finally:
            cv2.setNumThreads(threads_before)

    def _step(self, image, dt: float | None) -> TrackStep:
        t0 = time.perf_counter()
        gray, dt = self._checked_frame(image, dt)
        self.frame_index += 1
        fg, bg = self._fg, self._bg
        # 1.-2. Correspondences of both sets, one expansion fit per set.
        fit_fg, fit_bg = self._fit_sets(self._correspond(gray))
        n_fg, n_bg = len(fg.corners), len(bg.corners)
        # 3. Propagate each set with its own model, or the other's as a stand-in.
        fg_from = self._propagate(fg, fit_fg, bg.name, fit_bg)
        bg_from = self._propagate(bg, fit_bg, fg.name, fit_fg)
        # 4. Re-seed sets that have dwindled to k corners or fewer.
        drop_occluded_background(fg, bg)
        resets = self._reseed(gray)
        self._prev = gray
        # 5. Safe point from the larger label set, then the filter.
        primary = safe_point_set(fg, bg, fit_fg, fit_bg)
        primary_fit = None if primary is None else (fit_fg if primary is fg else fit_bg)
        measured = primary_fit is not None and primary_fit.status is not FitStatus.NO_MOTION
        raw = self._opening.visible_median(primary) if measured else None
        safe_point = self._safe_point.advance(raw, dt)
        self.last_step = self._make_step(
            classify_step(primary_fit, fit_fg, fit_bg, resets["foreground"], resets["background"]),
            **safe_point, safe_point_source=None if primary is None else primary.name,
            n_foreground_tracked=n_fg, n_background_tracked=n_bg,
            reset_foreground=resets["foreground"], reset_background=resets["background"],
            fit_foreground=fit_fg, fit_background=fit_bg,
            foreground_motion_from=fg_from, background_motion_from=bg_from,
            time_ms=(time.perf_counter() - t0) * 1e3,
        )
        return self.last_step

    def _checked_frame(self, image, dt: float | None) -> tuple[np.ndarray, float]:
        """The frame as gray uint8 (H, W) and the time step, s; bad input raises."""
        gray = as_gray_uint8(image, "image")
        check_same_shape([self._prev, gray], ["reference_image", "image"])
        dt = 1.0 / self.fps if dt is None else float(dt)
        if not (np.isfinite(dt) and dt > 0):
            raise InvalidInputError(f"dt must be a positive number of seconds, got {dt}")
        return gray, dt

    def _fit_sets(self, tracked) -> tuple[ExpansionFit, ExpansionFit]:
        """Fit each set's expansion to its point pairs; keep the corners that agree with it."""
        fits = []
        for s in (self._fg, self._bg):
            q0, q1 = tracked[s.name]
            fit = fit_expansion(q0, q1, min_points=MIN_FIT_POINTS, rng=self._rng)
            s.corners = q1[fit.inliers] if fit.usable else q1
            fits.append(fit)
        return fits[0], fits[1]

    @staticmethod
    def _propagate(s: PropagatedSet, own: ExpansionFit, other_name: str, other: ExpansionFit) -> str | None:
        """Move `s` by its own fit, else by the other set's; whose model moved it (None: not moved)."""
        if own.usable:
            s.apply(own)
            return s.name
        if other.usable:
            s.apply(other)
            return other_name
        s.motion = None  # nothing to extrapolate from next frame
        return None

    def _make_step(self, state: TrackState, **outcome) -> TrackStep:
        """A :class:`TrackStep` of this frame with the sets' current corners and similarities."""
        return TrackStep(
            frame_index=self.frame_index, state=state,
            corners_foreground=self._fg.corners.copy(), corners_background=self._bg.corners.copy(),
            foreground_matrix=self._fg.matrix, background_matrix=self._bg.matrix,
            opening_matrix=self._fg.matrix,
            _reference_foreground=self._fg.reference_mask,
            _reference_background=self._bg.reference_mask,
            _reference_opening=self._opening.mask,
            **outcome,
        )
