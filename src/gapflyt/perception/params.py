"""Parameters of TS²P (:class:`DetectionParams`) and its named presets.

Every pixel size is a fraction of the image diagonal, so the same defaults
work from 384×576 down to 32×48.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from types import MappingProxyType

from gapflyt._shared.validation import (
    MIN_IMAGE_SIDE_PX,
    check_bool,
    check_choice,
    check_integer,
    check_real,
    check_real_tuple,
)
from gapflyt.errors import InvalidInputError
from gapflyt.flow.backends import DEFAULT_FLOW_METHOD, check_flow_method
from gapflyt.perception.parallax import PARALLAX_MODELS
from gapflyt.perception.refine import DEFAULT_REFINE_METHOD, check_refinement

#: Backend of detect_gap's second attempt when the first finds no opening.
DEFAULT_FALLBACK_FLOW = "dis-medium"

__all__ = ["DEFAULT_FALLBACK_FLOW", "DetectionParams", "DETECTION_PRESETS", "detection_preset"]

# Closed-interval fields: name -> (low, high); None leaves a side open-ended.
_INTERVALS = {
    "smoothing_fraction": (0.0, 0.1),
    "close_radius_fraction": (0.0, 0.5),
    "open_radius_fraction": (0.0, 0.5),
    "min_area_fraction": (0.0, 1.0),
    "max_area_fraction": (0.0, 1.0),
    "min_solidity": (0.0, 1.0),
    "min_depth_contrast": (0.0, None),
    "min_motion_px": (0.0, None),
    "min_scan_motion_px": (0.0, None),
    "min_texture": (0.0, None),
    "min_relative_frame_quality": (0.0, 1.0),
}
_BOOLEANS = ("refine_at_analysis_size", "flow_at_analysis_size", "photometric_weighting", "aperture_weighting",
             "chain_flows", "wall_plane_flow")


@dataclass(frozen=True)
class DetectionParams:
    """Flow backends, refinement and tuning of TS²P; pixel sizes are fractions of the image diagonal.

    Attributes
    ----------
    flow : str or object
        Flow backend: a name of :func:`gapflyt.flow.available_methods`, or an
        object with a ``calc(gray0, gray1) -> flow`` method (e.g.
        :class:`gapflyt.perception.given_flow.GivenFlows`).
    fallback_flow : str or None
        Backend of a second attempt when the first finds no opening (a
        slower, more accurate one); None, or the same name as `flow`, for one
        attempt.
    refine : bool or str
        Refine the boundary of O with the reference image: True for the
        default method (:data:`gapflyt.perception.refine.DEFAULT_REFINE_METHOD`),
        False for none, or one of :data:`gapflyt.perception.refine.REFINE_METHODS`.
    smoothing_fraction : float
        In [0, 0.1]: standard deviation of the Gaussian applied to the depth
        proxy before differentiation, as a fraction of the image diagonal.
    canny_low, canny_high : float
        In (0, 1], low <= high: Canny hysteresis thresholds as fractions of
        the strongest gradients of the depth proxy (99.7th percentile), so
        that they depend neither on the scene's depths nor on how much the
        flow smears the discontinuity.
    close_radius_fraction : float
        In [0, 0.5]: radius of the circular kernel closing gaps in the edge map.
    open_radius_fraction : float
        In [0, 0.5]: radius of the circular kernel removing thin edge
        remnants after the hole filling.
    min_area_fraction, max_area_fraction : float
        In [0, 1], min <= max: accepted candidate area, as fractions of the
        image area.
    min_solidity : float
        In [0, 1]: smallest accepted ratio of candidate area to its convex
        hull's area.
    min_depth_contrast : float
        At least 0: smallest accepted ratio of the depth proxy inside the
        candidate to the depth proxy in the ring of wall around it, minus one
        (0.15 means the inside must look at least 15 % farther than its rim).
    border_margin_px : int
        At least 0: a candidate touching this band along the image border is
        rejected.
    min_motion_px : float
        At least 0: median flow magnitude, pixels, below which a frame is said
        to show no motion.
    min_scan_motion_px : float
        At least 0: the frame that moved most must show a median flow of at
        least this many pixels at the analysis size (short side
        `analysis_short_side_px`, so it is a share of the image); below it,
        as in a hover, the parallax is within the flow's noise and no gap is
        reported (:class:`~gapflyt.errors.NoMotionError`). At 0.5 px of 192 a
        rendered scan still gives the gap about half of the time, at 0.25 px
        rarely, and the benchmarks' scans move 2.6 px and more.
    min_texture : float
        At least 0: smallest accepted standard deviation of the reference
        frame's Laplacian (gray levels); below it the frame is called
        textureless.
    analysis_short_side_px : int
        At least :data:`gapflyt._shared.validation.MIN_IMAGE_SIDE_PX`: Ξ and
        the candidate search run at this shorter image side. Smaller frames
        are upsampled to it before the flow (its patch size is fixed in
        pixels, and at 32×48 a patch would cover the whole gap); larger ones
        keep their flow at full size for the boundary refinement, while Ξ is
        computed on the flow reduced to this size (the flow holds no finer
        depth detail, and at half size the candidate search has a quarter of
        the pixels). Results come back at the input size.
    parallax_model : {"translation", "lateral"}
        How relative inverse depth is read off the flow: "translation"
        estimates the scan's translation (its FOE) and divides its field
        out, so that forward drift does not read as depth; "lateral" is the
        paper's plain flow magnitude (a purely sideways scan).
    level_fractions : tuple of float
        Each in (0, 1): besides Ξ's edges, candidates are the blobs of the
        depth proxy above ``1 + f · span`` for each f (span: from the wall to
        the far side).
    upsampled_level_fractions : tuple of float
        Each in (0, 1): further levels for frames upsampled to
        `analysis_short_side_px`. The flow smears the depth step into the
        farther layer (its patches next to the edge follow the occluding
        wall), so the step's midpoint lies inside the true opening. At full
        size that strip is a few pixels, which refinement recovers; in
        upsampled frames the patches span 2-4 input pixels, a quarter of a
        small gap's area, and the low level recovers it (BENCHMARKS.md, the
        48×72 sweep). At full size the low level would take in wall around
        the gap instead.
    refine_at_analysis_size : bool
        Refine the boundary at the analysis size instead of the flow's size.
    flow_at_analysis_size : bool
        Run the flow itself on frames reduced to `analysis_short_side_px`
        (the fast preset): at 384×576 a quarter of the pixels, at the price
        of the full-size flow's detail at the boundary for the refinement.
    refine_max_frames : int or None
        At least 1: use at most this many scan frames (those with the largest
        motion) in the motion-based refinement; None uses all.
    photometric_weighting : bool
        Weight each frame's flow per pixel by how well it explains the
        reference (brightness constancy), so that occlusions and flow
        failures count less in the stack.
    min_relative_frame_quality : float
        In [0, 1]: frames whose mean photometric weight is below this share
        of the best frame's are left out of the stack.
    aperture_weighting : bool
        With the "translation" model, read the inverse depth in the metric of
        the reference's structure tensor (:mod:`gapflyt.perception.aperture`):
        on stripes only the flow across them counts, and the translation
        direction is fitted where the texture fixes the flow's direction.
    chain_flows : bool
        Match a scan frame far from the reference through the nearer scan
        frames and compose the flows
        (:func:`gapflyt.perception.flows.scan_flows`): each flow spans one step.
    wall_plane_flow : bool
        Replace the flow vectors that no rigid scene behind the wall plane can
        produce by the wall's homography flow
        (:func:`gapflyt.perception.wallplane.wall_consistent_flows`; computed
        flows only, not given ones).
    step_cut_fraction : float or None
        In (0, 1): each accepted candidate is grown into the nearby pixels
        beyond this share of its own depth step, from its rim's level (0) to
        its inside's (1) (:func:`gapflyt.perception.stepcut.grow_to_step_middle`);
        None leaves the candidates as the sources cut them. Near the wall's
        level (0.1) rather than the step's middle: the flow's support carries
        the wall's motion a few pixels into the gap (and the wall hides a band
        of the far side in the longer baselines), so the measured step sits
        inside the true contour and a mid-step cut makes every opening too
        small (shift tuning seeds 0-149: 116/150 passed at 0.25, 118 at 0.1;
        independent dev half 10/12 -> 11/12; 0.05 raised AFP).
    upsampled_step_cut_fraction : float or None
        The same share for frames upsampled to the analysis size (small
        inputs): there the flow's smear spans a fraction of an input pixel, so
        the measured step lies on the true contour and a cut near the wall's
        level only adds rim pixels, a large share of a small gap (48x72
        benchmark scenes: mean AFP 0.24 at 0.1). Their candidates already
        include the low ``upsampled_level_fractions``.
    step_cut_reach : float
        Greater than 0: that growth stays within this many of the
        candidate's equivalent radii.

    Raises
    ------
    InvalidInputError
        On construction, for any field outside its range or of the wrong
        type, naming the field; an unknown flow name raises
        :class:`~gapflyt.errors.UnknownBackendError`.

    References
    ----------
    .. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
       "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
       For Quadrotor Flight", IEEE RA-L 2018, Sec. II "Gap Detection using
       TS²P".
    """

    flow: str | object = DEFAULT_FLOW_METHOD
    fallback_flow: str | None = DEFAULT_FALLBACK_FLOW
    refine: bool | str = True
    smoothing_fraction: float = 0.002
    canny_low: float = 0.15
    canny_high: float = 0.35
    close_radius_fraction: float = 0.008
    open_radius_fraction: float = 0.006
    min_area_fraction: float = 0.002
    max_area_fraction: float = 0.6
    min_solidity: float = 0.5
    min_depth_contrast: float = 0.15
    border_margin_px: int = 1
    min_motion_px: float = 0.15
    min_scan_motion_px: float = 0.5
    min_texture: float = 2.0
    analysis_short_side_px: int = 192
    parallax_model: str = "translation"
    level_fractions: tuple[float, ...] = (0.25, 0.5)
    upsampled_level_fractions: tuple[float, ...] = (0.1,)
    refine_at_analysis_size: bool = False
    flow_at_analysis_size: bool = False
    refine_max_frames: int | None = None
    photometric_weighting: bool = True
    min_relative_frame_quality: float = 0.8
    aperture_weighting: bool = False
    chain_flows: bool = True
    wall_plane_flow: bool = True
    step_cut_fraction: float | None = 0.1
    upsampled_step_cut_fraction: float | None = 0.25
    step_cut_reach: float = 1.5

    def __post_init__(self):
        check_flow_method(self.flow, "flow")
        if self.fallback_flow is not None:
            check_flow_method(self.fallback_flow, "fallback_flow", allow_object=False)
        check_refinement(self.refine, "refine")
        for name, (low, high) in _INTERVALS.items():
            check_real(getattr(self, name), name, low, high)
        for name in ("canny_low", "canny_high"):
            check_real(getattr(self, name), name, 0.0, 1.0, low_open=True)
        _check_ordered(self, "canny_low", "canny_high")
        _check_ordered(self, "min_area_fraction", "max_area_fraction")
        check_integer(self.border_margin_px, "border_margin_px", 0)
        check_integer(self.analysis_short_side_px, "analysis_short_side_px", MIN_IMAGE_SIDE_PX)
        check_choice(self.parallax_model, "parallax_model", PARALLAX_MODELS)
        for name in ("level_fractions", "upsampled_level_fractions"):
            check_real_tuple(getattr(self, name), name, 0.0, 1.0, low_open=True, high_open=True)
        for name in _BOOLEANS:
            check_bool(getattr(self, name), name)
        check_integer(self.refine_max_frames, "refine_max_frames", 1, allow_none=True)
        for name in ("step_cut_fraction", "upsampled_step_cut_fraction"):
            if getattr(self, name) is not None:
                check_real(getattr(self, name), name, 0.0, 1.0, low_open=True, high_open=True)
        check_real(self.step_cut_reach, "step_cut_reach", 0.0, None, low_open=True)

    @property
    def refine_method(self) -> str | None:
        """Name of the refinement method `refine` selects, None for no refinement."""
        if isinstance(self.refine, str):
            return self.refine
        return DEFAULT_REFINE_METHOD if self.refine else None

    def record(self) -> dict:
        """JSON-ready values of every field (a backend object by its name)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        if not isinstance(self.flow, str):
            values["flow"] = str(getattr(self.flow, "name", self.flow))
        values["refine"] = self.refine_method or "none"
        return values


def _check_ordered(params: DetectionParams, low_name: str, high_name: str) -> None:
    low, high = getattr(params, low_name), getattr(params, high_name)
    if low > high:
        raise InvalidInputError(f"{low_name} must be <= {high_name}, got {low!r} > {high!r}")


#: Named speed/accuracy trade-offs of TS²P.
#:
#: ``"default"``
#:     dis-balanced flow (dis-medium when it finds nothing), translation-aware
#:     parallax with photometric weights, ``"auto"`` refinement.
#: ``"accurate"``
#:     dis-medium flow throughout.
#: ``"fast"``
#:     dis-quick flow (ultrafast settings) on frames reduced to the analysis
#:     size, the paper's lateral-scan parallax without photometric weights
#:     (so no forward drift during the scan), edge and mid-level candidates
#:     only, layers refinement at the analysis size on the two frames that
#:     moved most.
DETECTION_PRESETS: Mapping[str, DetectionParams] = MappingProxyType({
    "default": DetectionParams(),
    "accurate": DetectionParams(flow=DEFAULT_FALLBACK_FLOW, fallback_flow=None),
    "fast": DetectionParams(
        flow="dis-quick", fallback_flow=None, refine="layers",
        parallax_model="lateral", photometric_weighting=False, min_relative_frame_quality=0.0,
        level_fractions=(0.5,), refine_at_analysis_size=True, flow_at_analysis_size=True,
        refine_max_frames=2,
    ),
})


def detection_preset(name: str) -> DetectionParams:
    """The parameters of :data:`DETECTION_PRESETS` called `name`.

    Raises
    ------
    InvalidInputError
        For an unknown preset name, listing the valid ones.
    """
    if name not in DETECTION_PRESETS:
        raise InvalidInputError(f"unknown detection preset {name!r}; valid: {', '.join(DETECTION_PRESETS)}")
    return DETECTION_PRESETS[name]
