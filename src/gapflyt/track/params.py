"""Options of the gap tracker: one frozen, fully validated dataclass.

:class:`TrackerParams` holds what a :class:`~gapflyt.track.tracker.GapTracker`
is configured with (re-seeding thresholds, label-set radii, corner detection,
KLT); what belongs to one run (the frame rate, the Kalman filter object) is
passed to the tracker itself. Options that default to a value derived from
the image size are None until :meth:`TrackerParams.klt_for` resolves them.

References
----------
.. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
   "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
   For Quadrotor Flight", IEEE RA-L 2018, Sec. III-B (k_F = 40, k_B = 20).
"""

from __future__ import annotations

from dataclasses import dataclass

from gapflyt._shared.validation import check_choice, check_integer, check_real
from gapflyt.errors import InvalidInputError
from gapflyt.track.klt import FB_MODES, default_pyramid_levels, default_window_px

__all__ = ["TrackerParams", "KltSettings"]


@dataclass(frozen=True)
class KltSettings:
    """The tracker's KLT options resolved for one image size.

    Attributes
    ----------
    window_px : int
        KLT window side, px (odd, >= 3).
    pyramid_levels : int
        Pyramid depth of a pass from scratch (0 = single scale).
    predicted_pyramid_levels : int
        Pyramid depth of a pass started from predicted positions.
    fb_max_error_px : float
        Forward–backward error bound, px.
    fb_mode : {"independent", "seeded"}
        Backward pass of the check; see :func:`~gapflyt.track.klt.track_corners`.
    """

    window_px: int
    pyramid_levels: int
    predicted_pyramid_levels: int
    fb_max_error_px: float
    fb_mode: str


@dataclass(frozen=True)
class TrackerParams:
    """Configuration of :class:`~gapflyt.track.tracker.GapTracker` (GapFlyt Sec. III-B).

    Attributes
    ----------
    k_foreground, k_background : int
        Re-seed a set's corners when no more than this many survive a frame
        (the paper's k_F = 40, k_B = 20), >= 0. When the last seeding found
        fewer than 2k corners (small images), the threshold is half of what
        it found instead, so that a set is not re-seeded on every frame.
    max_corners_foreground, max_corners_background : int
        Corners detected per set at (re)seeding; must exceed the k's.
    outer_radius_px, inner_radius_px, core_radius_px : float or None
        Radii r1 > r2 and r3 of the label-set kernels, px (>= 0); None
        derives them from the opening, see
        :func:`~gapflyt.track.labelsets.label_sets`.
    window_px : int or None
        KLT window side, px (>= 3); None scales it with the image diagonal.
    pyramid_levels : int or None
        KLT pyramid depth (>= 0); None keeps the coarsest level at least
        eight windows across.
    predicted_pyramid_levels : int or None
        Pyramid depth used when the corners' positions are predicted from the
        previous frame's motion (constant image velocity of each set's
        expansion model), >= 0. The pyramid then only bridges the
        prediction's error, so fewer levels do, which roughly halves the cost
        of KLT. None: ``pyramid_levels - 1`` (at least 0). When too few
        corners survive such a pass, the frame is tracked again from scratch
        with `pyramid_levels`.
    fb_max_error_px : float
        Forward–backward error bound of KLT, px (> 0).
    fb_mode : {"independent", "seeded"}
        Backward pass of the check; see :func:`~gapflyt.track.klt.track_corners`.
    min_distance_px : float or None
        Least distance between detected corners, px (>= 0); None derives it
        from each set's area.
    corner_quality : float
        Shi–Tomasi quality level relative to the strongest corner, in (0, 1).
    num_threads : int or None
        OpenCV threads during a tracking step (restored afterwards), >= 1.
        Default 1: a frame's work (two KLT passes over ~200 corners) is too
        small to pay for waking OpenCV's thread pool (see BENCHMARKS.md).
        None leaves OpenCV's setting alone.

    Raises
    ------
    InvalidInputError
        When a field is of the wrong type or out of its range, or a
        ``max_corners_*`` does not exceed its ``k_*``.
    """

    k_foreground: int = 40
    k_background: int = 20
    max_corners_foreground: int = 80
    max_corners_background: int = 60
    outer_radius_px: float | None = None
    inner_radius_px: float | None = None
    core_radius_px: float | None = None
    window_px: int | None = None
    pyramid_levels: int | None = None
    predicted_pyramid_levels: int | None = None
    fb_max_error_px: float = 1.0
    fb_mode: str = "independent"
    min_distance_px: float | None = None
    corner_quality: float = 0.01
    num_threads: int | None = 1

    def __post_init__(self) -> None:
        checked = {
            "k_foreground": check_integer(self.k_foreground, "k_foreground", 0),
            "k_background": check_integer(self.k_background, "k_background", 0),
            "max_corners_foreground": check_integer(self.max_corners_foreground, "max_corners_foreground", 1),
            "max_corners_background": check_integer(self.max_corners_background, "max_corners_background", 1),
            "window_px": check_integer(self.window_px, "window_px", 3, allow_none=True),
            "pyramid_levels": check_integer(self.pyramid_levels, "pyramid_levels", 0, allow_none=True),
            "predicted_pyramid_levels": check_integer(
                self.predicted_pyramid_levels, "predicted_pyramid_levels", 0, allow_none=True
            ),
            "num_threads": check_integer(self.num_threads, "num_threads", 1, allow_none=True),
            "fb_max_error_px": check_real(self.fb_max_error_px, "fb_max_error_px", 0.0, low_open=True),
            "min_distance_px": check_real(self.min_distance_px, "min_distance_px", 0.0, allow_none=True),
            "corner_quality": check_real(
                self.corner_quality, "corner_quality", 0.0, 1.0, low_open=True, high_open=True
            ),
            "fb_mode": check_choice(self.fb_mode, "fb_mode", FB_MODES),
        }
        for name in ("outer_radius_px", "inner_radius_px", "core_radius_px"):
            checked[name] = check_real(getattr(self, name), name, 0.0, allow_none=True)
        for name, value in checked.items():
            object.__setattr__(self, name, value)  # ints as int, reals as float
        self._check_set_sizes()
        outer, inner = self.outer_radius_px, self.inner_radius_px
        if outer is not None and inner is not None and not outer > inner:
            raise InvalidInputError(
                f"outer_radius_px ({outer:g}) must exceed inner_radius_px ({inner:g}) so that F is a ring"
            )

    def _check_set_sizes(self) -> None:
        for name in ("foreground", "background"):
            k, m = getattr(self, f"k_{name}"), getattr(self, f"max_corners_{name}")
            if m <= k:
                raise InvalidInputError(
                    f"max_corners_{name} ({m}) must exceed k_{name} ({k}), otherwise the "
                    f"{name} would be re-seeded on every frame"
                )

    def klt_for(self, shape: tuple[int, int]) -> KltSettings:
        """The KLT options for frames of `shape` (H, W), px, with the size-derived defaults filled in."""
        window = default_window_px(shape) if self.window_px is None else self.window_px
        levels = default_pyramid_levels(shape, window) if self.pyramid_levels is None else self.pyramid_levels
        predicted = max(0, levels - 1) if self.predicted_pyramid_levels is None else self.predicted_pyramid_levels
        return KltSettings(
            window_px=window,
            pyramid_levels=levels,
            predicted_pyramid_levels=predicted,
            fb_max_error_px=self.fb_max_error_px,
            fb_mode=self.fb_mode,
        )
