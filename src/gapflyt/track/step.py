"""What one tracking step reports: :class:`TrackState` and :class:`TrackStep`.

References
----------
.. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
   "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
   For Quadrotor Flight", IEEE RA-L 2018, Sec. III-B (tracking of F and B,
   their resets, tracking with one set only).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from gapflyt.track.expansion import ExpansionFit, FitStatus, warp_mask

__all__ = ["TrackState", "TrackStep", "classify_step"]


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


def classify_step(
    safe_point_fit: ExpansionFit | None,
    fit_foreground: ExpansionFit,
    fit_background: ExpansionFit,
    reset_foreground: bool,
    reset_background: bool,
) -> TrackState:
    """The headline state of a step, most important first.

    Parameters
    ----------
    safe_point_fit : ExpansionFit or None
        The fit of the set that gives the safe point; None when neither
        set's motion could be fitted.
    fit_foreground, fit_background : ExpansionFit
        This frame's fits of F and B.
    reset_foreground, reset_background : bool
        Which sets were re-seeded this frame.
    """
    if safe_point_fit is None:
        return TrackState.LOST
    if safe_point_fit.status is FitStatus.NO_MOTION:
        return TrackState.NO_MOTION
    if reset_foreground and reset_background:
        return TrackState.RESET_BOTH
    if reset_foreground:
        return TrackState.RESET_FOREGROUND
    if reset_background:
        return TrackState.RESET_BACKGROUND
    if not fit_background.usable:
        return TrackState.FOREGROUND_ONLY
    if not fit_foreground.usable:
        return TrackState.BACKGROUND_ONLY
    if safe_point_fit.status is FitStatus.NO_EXPANSION:
        return TrackState.NO_EXPANSION
    return TrackState.TRACKING


@dataclass(eq=False, kw_only=True)
class TrackStep:
    """Result of :meth:`GapTracker.step <gapflyt.track.tracker.GapTracker.step>` for one frame.

    All fields are keyword arguments; those that describe this frame's
    outcome default to "nothing happened" (no measurement, no reset, no fit).

    Attributes
    ----------
    frame_index : int
        0 for the reference frame, then 1, 2, ...
    state : TrackState
        The headline outcome; the flags below carry the details.
    corners_foreground, corners_background : ndarray of float32, shape (N, 2)
        Corners (x, y) of F and B to be tracked into the next frame (after any
        re-seeding), px.
    foreground_matrix, background_matrix, opening_matrix : ndarray, shape (2, 3)
        Similarities from the reference frame to this frame.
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
    filter_rejected : bool
        The Kalman gate rejected this frame's measurement as a jump.
    time_ms : float
        Wall time of the step, ms (masks are computed lazily, not included).
    """

    frame_index: int
    state: TrackState
    corners_foreground: np.ndarray
    corners_background: np.ndarray
    foreground_matrix: np.ndarray
    background_matrix: np.ndarray
    opening_matrix: np.ndarray
    safe_point_raw: tuple[float, float] | None = None
    safe_point_filtered: tuple[float, float] | None = None
    safe_point_stale: bool = False
    safe_point_source: str | None = None
    n_foreground_tracked: int = 0
    n_background_tracked: int = 0
    reset_foreground: bool = False
    reset_background: bool = False
    fit_foreground: ExpansionFit | None = None
    fit_background: ExpansionFit | None = None
    foreground_motion_from: str | None = None
    background_motion_from: str | None = None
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
