"""Corner bookkeeping of the two label sets: KLT correspondences and re-seeding.

Each frame the Shi–Tomasi corners of F and of B are tracked with pyramidal
KLT and a forward–backward check, in one call for both sets, starting from
where each set's last frame-to-frame model puts them (constant image
velocity), so that a pyramid one level shallower suffices; a frame in which
that loses many corners (a jolt) is tracked again from scratch. A set whose
corners have dwindled to ``<= k`` is re-seeded inside the set as propagated
to the current frame.

References
----------
.. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
   "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
   For Quadrotor Flight", IEEE RA-L 2018, Sec. III-B (resetting the corners
   of F and B when no more than k_F, k_B remain).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from gapflyt.track.klt import _track
from gapflyt.track.params import KltSettings
from gapflyt.track.propagation import PropagatedSet, background_partly_occluded

__all__ = [
    "PREDICTION_MIN_KEPT",
    "KLT_ITERATIONS",
    "PREDICTED_KLT_ITERATIONS",
    "klt_correspondences",
    "drop_occluded_background",
    "reseed_dwindled_sets",
]

#: Fraction of the corners a predicted KLT pass must keep; below it the
#: prediction is taken as wrong (a jolt) and the frame tracked from scratch.
PREDICTION_MIN_KEPT = 0.6
#: KLT iterations per pyramid level, from scratch and from a prediction
#: (which starts within about a pixel, so LK converges in a few steps).
KLT_ITERATIONS = 10
PREDICTED_KLT_ITERATIONS = 5

#: Point pairs (previous frame, this frame), each float32 (M, 2) px, per set name.
Correspondences = dict[str, tuple[np.ndarray, np.ndarray]]


def klt_correspondences(
    previous: np.ndarray, gray: np.ndarray, fg: PropagatedSet, bg: PropagatedSet, klt: KltSettings
) -> Correspondences:
    """Point pairs of F's and B's corners from `previous` to `gray` (uint8 (H, W)), one KLT call.

    When both sets have a last motion, the corners start at its prediction
    with ``klt.predicted_pyramid_levels``; if fewer than
    :data:`PREDICTION_MIN_KEPT` of them survive, the frame is tracked again
    from scratch with ``klt.pyramid_levels``.
    """
    n_f = len(fg.corners)
    both = np.concatenate([fg.corners, bg.corners])
    if len(both) and fg.motion is not None and bg.motion is not None:
        guess = np.concatenate([fg.predict(fg.corners), bg.predict(bg.corners)])
        p0, p1, keep = _track(previous, gray, both, klt.window_px, klt.predicted_pyramid_levels,
                              klt.fb_max_error_px, PREDICTED_KLT_ITERATIONS, klt.fb_mode, guess)
        if np.count_nonzero(keep) < PREDICTION_MIN_KEPT * len(both):
            p0, p1, keep = _track_from_scratch(previous, gray, both, klt)
    else:
        p0, p1, keep = _track_from_scratch(previous, gray, both, klt)
    n_f_kept = int(np.count_nonzero(keep[:n_f]))
    return {
        fg.name: (p0[:n_f_kept], p1[:n_f_kept]),
        bg.name: (p0[n_f_kept:], p1[n_f_kept:]),
    }


def _track_from_scratch(previous, gray, points, klt: KltSettings):
    return _track(previous, gray, points, klt.window_px, klt.pyramid_levels,
                  klt.fb_max_error_px, KLT_ITERATIONS, klt.fb_mode)


def drop_occluded_background(fg: PropagatedSet, bg: PropagatedSet) -> None:
    """Forget corners of B that the opening, which moves with F, no longer shows.

    B is the background seen through the opening, propagated with the
    background's motion; the opening's outline lies on the foreground
    wall and moves with F. Approaching, the opening grows faster than the
    background behind it and B stays inside; moving away (a back-off,
    or drift), the foreground wall occludes B's outer part, and corners
    tracked there would slide along the occluding edge.
    """
    if len(bg.corners) and background_partly_occluded(fg, bg):
        bg.corners = bg.corners[bg.contains(bg.corners, carrier=fg)]


def reseed_dwindled_sets(
    gray: np.ndarray,
    fg: PropagatedSet,
    bg: PropagatedSet,
    detect: Callable[[np.ndarray, np.ndarray, int], np.ndarray],
) -> dict[str, bool]:
    """Re-seed the sets that have dwindled to their threshold or fewer corners; which were.

    Parameters
    ----------
    gray : ndarray of uint8, shape (H, W)
        The current frame.
    fg, bg : PropagatedSet
        F and B, already propagated to the current frame.
    detect : callable
        ``detect(gray, mask, max_corners)`` -> float32 (N, 2) corners, px.

    Returns
    -------
    dict
        ``{"foreground": bool, "background": bool}``.
    """
    resets = {}
    for s in (fg, bg):
        resets[s.name] = len(s.corners) <= s.reset_threshold
        if resets[s.name]:
            mask = s.current_mask()
            if s is bg and fg.motion is not None:
                mask &= s.current_mask(carrier=fg)  # only where the opening shows it
            s.seed(detect(gray, mask, s.max_corners))
    return resets
