"""TS²P gap detection: Temporally Stacked Spatial Parallax.

While the camera translates with Ω ≈ 0 and little forward motion, the flow
magnitude at a pixel is proportional to the inverse depth of the surface seen
there. Stacking (averaging) the magnitudes of the flows from one reference
frame to N scan frames reduces the flow noise by √N; inverting the stack gives
an image that is proportional to depth, and its spatial derivative Ξ is large
exactly on the contour of the gap, where the depth jumps from the foreground
wall to the background.

:func:`detect_gap` runs the stages, each in its own module:

1. :mod:`~gapflyt.perception.frames`: checked frames at the flow's size,
2. :mod:`~gapflyt.perception.flows`: dense flow from the reference to each
   scan frame (:mod:`gapflyt.flow`), and its copy at the analysis size,
3. :mod:`~gapflyt.perception.parallax`: the stack of the frames that the
   flow explains well, inverted and normalised (``depth_proxy``), and Ξ,
4. :mod:`~gapflyt.perception.candidates`: Canny edges and levels of the
   depth proxy, the candidate blobs and their checks, the opening O,
5. :mod:`~gapflyt.perception.refine`: O's boundary re-decided with the images.

Its parameters are :class:`DetectionParams`; :data:`DETECTION_PRESETS` names
a few.

References
----------
.. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
   "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
   For Quadrotor Flight", IEEE RA-L 2018, Sec. II "Gap Detection using TS²P".
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from gapflyt.errors import InvalidInputError
from gapflyt.perception.candidates import CandidateChoice, choose_opening, contour_of
from gapflyt.perception.flows import AnalysisScan, at_analysis_size, check_motion, scan_flows
from gapflyt.perception.frames import ScanImages, prepare_scan, resize_image, resize_mask, select_frames
from gapflyt.perception.parallax import (
    depth_proxy_from_flow,
    relative_inverse_depth,
    stacked_flow_magnitude,
    xi_from_depth_proxy,
)
from gapflyt.perception.params import (
    DEFAULT_FALLBACK_FLOW,
    DETECTION_PRESETS,
    DetectionParams,
    detection_preset,
)
from gapflyt.perception.refine import choose_refinement, refine_opening

__all__ = [
    "DEFAULT_FALLBACK_FLOW",
    "DETECTION_PRESETS",
    "detection_preset",
    "DetectionParams",
    "Detection",
    "detect_gap",
]


@dataclass
class Detection:
    """Result of :func:`detect_gap`.

    Attributes
    ----------
    found : bool
        Whether an opening was accepted.
    reason : str
        Why no opening was accepted (empty when `found`).
    opening : ndarray of bool, shape (H, W)
        The opening O in the reference frame (all False when not found).
    contour : ndarray of float, shape (K, 2)
        The contour C of O as a closed polygon, (x, y) pixels.
    confidence : float
        In [0, 1]: how clearly the opening stands out in depth from its rim.
    depth_contrast : float
        Median depth proxy inside O divided by that of its rim, minus one.
    xi : ndarray of float32, shape (H, W)
        Ξ, the gradient magnitude of the inverse stacked flow magnitude.
    depth_proxy : ndarray of float32, shape (H, W)
        Inverse stacked flow magnitude, normalised so the foreground is ~1.
    mean_flow_magnitude : ndarray of float32, shape (H, W)
        Stacked (mean) flow magnitude over the N scan frames, pixels.
    unrefined_opening : ndarray of bool, shape (H, W)
        O before boundary refinement (equal to `opening` without refinement).
    timings_ms : dict of str to float
        Wall time of each stage, milliseconds.
    params : dict
        Every parameter used, for the record.
    """

    found: bool
    reason: str
    opening: np.ndarray
    contour: np.ndarray
    confidence: float
    depth_contrast: float
    xi: np.ndarray
    depth_proxy: np.ndarray
    mean_flow_magnitude: np.ndarray
    unrefined_opening: np.ndarray
    timings_ms: dict[str, float] = field(default_factory=dict)
    params: dict = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        return self.opening.shape

    @property
    def area_px(self) -> int:
        return int(self.opening.sum())

    @property
    def centroid(self) -> tuple[float, float] | None:
        """Mean (x, y) of O in pixels, or None when nothing was found."""
        if not self.found:
            return None
        ys, xs = np.nonzero(self.opening)
        return float(xs.mean()), float(ys.mean())

    @property
    def median_point(self) -> tuple[float, float] | None:
        """Coordinate-wise median (x, y) of O in pixels (the paper's safe point)."""
        if not self.found:
            return None
        ys, xs = np.nonzero(self.opening)
        return float(np.median(xs)), float(np.median(ys))

    def summary(self) -> dict:
        """JSON-ready description (no images)."""
        return {
            "found": self.found,
            "reason": self.reason,
            "image_size": list(self.shape),
            "area_px": self.area_px,
            "contour_xy": np.round(self.contour, 2).tolist(),
            "centroid_xy": self.centroid,
            "median_xy": self.median_point,
            "confidence": round(float(self.confidence), 4),
            "depth_contrast": round(float(self.depth_contrast), 4),
            "timings_ms": {k: round(v, 3) for k, v in self.timings_ms.items()},
            "params": self.params,
        }


def detect_gap(
    reference,
    frames: Sequence,
    params: DetectionParams | None = None,
    *,
    max_workers: int = 2,
) -> Detection:
    """Detect the gap seen in `reference` from the parallax in a scan (TS²P).

    When no opening is found with ``params.flow``, the scan is analysed once
    more with ``params.fallback_flow`` (a slower, more accurate backend): most
    scans are settled by the fast flow, the hard ones (large untextured
    areas, repetitive texture) get the accurate one. The timings then cover
    both attempts.

    Parameters
    ----------
    reference : array_like, shape (H, W) or (H, W, 3)
        Reference frame in which the whole gap is visible, gray or RGB.
    frames : sequence of array_like, shape (H, W) or (H, W, 3)
        The N ≥ 1 other scan frames; flow is computed from `reference` to each.
    params : DetectionParams, optional
        Flow backends, refinement and tuning (:data:`DETECTION_PRESETS` names
        a few); the defaults are scale-free.
    max_workers : int
        Threads for the N flow computations.

    Returns
    -------
    Detection
        ``found`` tells whether an opening was accepted; ``reason`` says why not.

    Raises
    ------
    InvalidInputError
        `params` that is not a :class:`DetectionParams`, fewer than one scan
        frame, frames of different sizes, unreadable arrays, a textureless
        reference (:class:`~gapflyt.errors.NoTextureError`) or no motion
        between the frames (:class:`~gapflyt.errors.NoMotionError`).

    References
    ----------
    .. [1] GapFlyt (RA-L 2018), Sec. II "Gap Detection using TS²P".
    """
    if params is None:
        params = DetectionParams()
    elif not isinstance(params, DetectionParams):
        raise InvalidInputError(f"params must be a DetectionParams, got {type(params).__name__}")
    first = _detect_once(reference, frames, params.flow, params, max_workers)
    fallback = params.fallback_flow
    if first.found or not fallback or fallback == params.flow:
        return first
    second = _detect_once(reference, frames, fallback, params, max_workers)
    second.timings_ms = {
        **second.timings_ms,
        "first_attempt": first.timings_ms["total"],
        "total": first.timings_ms["total"] + second.timings_ms["total"],
    }
    second.params["first_attempt"] = {"flow": first.params["flow"], "reason": first.reason}
    return second


@dataclass(frozen=True)
class _Stack:
    """Output of the parallax stage, at the analysis size."""

    mean_magnitude: np.ndarray  # plain mean flow magnitude of all frames, analysis pixels
    medians: list[float]  # median flow magnitude of each frame, analysis pixels
    frames_used: list[int]  # frames kept in the stack
    depth_proxy: np.ndarray
    xi: np.ndarray


def _ms_since(t: float) -> float:
    return (time.perf_counter() - t) * 1e3


def _parallax_stage(analysis: AnalysisScan, params: DetectionParams, to_input_px: float) -> _Stack:
    """Motion check, frame selection, stacked relative inverse depth, depth proxy and Ξ."""
    mean_mag, medians = stacked_flow_magnitude(analysis.flows)
    check_motion(medians, to_input_px, params.min_motion_px)
    used, weights = select_frames(
        analysis.reference, analysis.frames, analysis.flows,
        min_relative_quality=params.min_relative_frame_quality, weighting=params.photometric_weighting,
    )
    if params.parallax_model == "lateral" and weights is None and len(used) == len(analysis.flows):
        parallax = mean_mag  # the paper's stack, already computed for the motion check
    else:
        parallax = relative_inverse_depth([analysis.flows[k] for k in used], weights, params.parallax_model)
    sigma = max(0.0, params.smoothing_fraction * analysis.diagonal_px)
    depth_proxy = depth_proxy_from_flow(parallax, smoothing_px=sigma)
    return _Stack(mean_mag, medians, used, depth_proxy, xi_from_depth_proxy(depth_proxy))


def _refinement_inputs(opening: np.ndarray, scan: ScanImages, flows: list, analysis: AnalysisScan,
                       params: DetectionParams):
    """(opening, image, frames, flows) at the size the refinement runs at."""
    if params.refine_at_analysis_size:
        ah, aw = analysis.shape
        return opening, resize_image(scan.reference_image, (aw, ah), cv2.INTER_AREA), analysis.frames, analysis.flows
    # Back to the flow's resolution, where refinement has the full images.
    fh, fw = scan.shape
    return resize_mask(opening, (fw, fh)), scan.reference_image, scan.frames, flows


def _refine(opening, image, frames, flows, stack: _Stack, params: DetectionParams, record: dict) -> np.ndarray:
    """O refined by ``params.refine_method`` on the stack's frames (the most moving ones when limited)."""
    method = params.refine_method
    if method == "auto":
        method = choose_refinement(opening, image)
    record["refine_used"] = method
    used = stack.frames_used
    if params.refine_max_frames is not None and len(used) > params.refine_max_frames:
        # The frames that moved most separate the two layers best.
        used = sorted(sorted(used, key=lambda k: -stack.medians[k])[: params.refine_max_frames])
    return refine_opening(
        opening, image, method=method, frames=[frames[k] for k in used], flows=[flows[k] for k in used],
    )


def _record(flow, params: DetectionParams, scan: ScanImages, analysis: AnalysisScan, stack: _Stack) -> dict:
    """Every parameter used and the sizes the stages ran at, for ``Detection.params``."""
    values = params.record()
    return {
        **values,
        "flow": flow if isinstance(flow, str) else values["flow"],
        "n_frames": len(scan.frames),
        "frames_used": [k + 1 for k in stack.frames_used],
        "image_size": list(scan.input_shape),
        "flow_size": list(scan.shape),
        "analysis_size": list(analysis.shape),
    }


def _detection(choice: CandidateChoice, opening, unrefined, stack: _Stack, scan: ScanImages,
               analysis: AnalysisScan, to_input_px: float, timings: dict, record: dict) -> Detection:
    """The result at the input size: masks, contour, confidence and the maps of the stack."""
    h, w = scan.input_shape
    # Ξ is a gradient per analysis pixel: rescale it to per input pixel.
    xi = resize_image(stack.xi, (w, h), cv2.INTER_LINEAR) * np.float32(analysis.shape[1] / w)
    depth_proxy = resize_image(stack.depth_proxy, (w, h), cv2.INTER_LINEAR)
    magnitude = resize_image(stack.mean_magnitude, (w, h), cv2.INTER_LINEAR) * np.float32(to_input_px)
    found = opening is not None
    if not found:
        opening = unrefined = np.zeros((h, w), bool)
    else:
        opening, unrefined = resize_mask(opening, (w, h)), resize_mask(unrefined, (w, h))
    return Detection(
        found=found, reason=choice.reason, opening=opening,
        contour=contour_of(opening) if found else np.zeros((0, 2)),
        confidence=float(1.0 - np.exp(-choice.depth_contrast / 0.3)) if found else 0.0,
        depth_contrast=choice.depth_contrast, xi=xi, depth_proxy=depth_proxy, mean_flow_magnitude=magnitude,
        unrefined_opening=unrefined, timings_ms=timings, params=record,
    )


def _detect_once(reference, frames, flow, params: DetectionParams, max_workers: int) -> Detection:
    """One TS²P analysis of the scan with the backend `flow` (see :func:`detect_gap`)."""
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    scan = prepare_scan(
        reference, frames, min_texture=params.min_texture,
        analysis_short_side_px=params.analysis_short_side_px, flow_at_analysis_size=params.flow_at_analysis_size,
    )
    timings["validate"] = _ms_since(t0)

    t = time.perf_counter()
    flows = scan_flows(scan.reference, scan.frames, flow=flow, max_workers=max_workers)
    timings["flow"] = _ms_since(t)

    t = time.perf_counter()
    analysis = at_analysis_size(scan.reference, scan.frames, flows, params.analysis_short_side_px)
    # Flow magnitudes in input pixels (the flow ran rescaled, the analysis shrunk).
    to_input_px = 1.0 / (scan.scale * analysis.shrink)
    stack = _parallax_stage(analysis, params, to_input_px)
    timings["xi"] = _ms_since(t)

    t = time.perf_counter()
    choice = choose_opening(stack.depth_proxy, stack.xi, params, analysis.diagonal_px, upsampled=scan.scale > 1.0)
    timings["morphology"] = _ms_since(t)

    record = _record(flow, params, scan, analysis, stack)
    opening = unrefined = None
    if choice.opening is not None:
        opening, image, refine_frames, refine_flows = _refinement_inputs(choice.opening, scan, flows, analysis, params)
        unrefined = opening
        if params.refine:
            t = time.perf_counter()
            opening = _refine(opening, image, refine_frames, refine_flows, stack, params, record)
            timings["refine"] = _ms_since(t)
    timings["total"] = _ms_since(t0)
    return _detection(choice, opening, unrefined, stack, scan, analysis, to_input_px, timings, record)
