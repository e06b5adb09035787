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
   scan frame (:mod:`gapflyt.flow`), the vectors no rigid scene behind the
   wall plane can produce replaced by the wall's
   (:mod:`~gapflyt.perception.wallplane`), and its copy at the analysis size,
3. :mod:`~gapflyt.perception.parallax`: the stack of the frames that the
   flow explains well, inverted and normalised (``depth_proxy``), and Ξ,
4. :mod:`~gapflyt.perception.candidates`: Canny edges and levels of the
   depth proxy, the candidate blobs and their checks, the opening O,
5. :mod:`~gapflyt.perception.textureless`: blank far sides enclosed by the
   wall joined to their opening, then :mod:`~gapflyt.perception.refine`:
   each opening's boundary re-decided with the images,
6. :mod:`~gapflyt.perception.openings`: the openings ranked by how well the
   vehicle fits through them, the main one first, or the gap that runs out
   of the image, and the confidence.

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
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from gapflyt.errors import InvalidInputError, NoMotionError
from gapflyt.geometry.morphology import fill_holes
from gapflyt.perception.aperture import TENSOR_SIGMA_FRACTION, aperture_tensor
from gapflyt.perception.candidates import CLEAR_DEPTH_CONTRAST, CandidateChoice, choose_opening, contour_of
from gapflyt.perception.confidence import OpeningEvidence, confidence_from_evidence
from gapflyt.perception.flows import AnalysisScan, at_analysis_size, check_motion, scan_flows
from gapflyt.perception.frames import ScanImages, prepare_scan, resize_image, resize_mask, select_frames, texture_level
from gapflyt.perception.openings import BorderCut, border_cut_of, rank_openings
from gapflyt.perception.orderstats import sampled_median
from gapflyt.perception.parallax import (
    depth_proxy_from_flow,
    mean_of_magnitudes,
    photometric_weights,
    relative_inverse_depth,
    xi_from_depth_proxy,
)
from gapflyt.perception.params import (
    DEFAULT_FALLBACK_FLOW,
    DETECTION_PRESETS,
    DetectionParams,
    detection_preset,
)
from gapflyt.perception.refine import choose_refinement, refine_opening
from gapflyt.perception.textureless import (
    blank_pixels,
    extend_into_textureless,
    may_extend,
    untrusted_flow,
    untrusted_flow_near,
)
from gapflyt.perception.wallplane import wall_consistent_flows

__all__ = [
    "DEFAULT_FALLBACK_FLOW",
    "DETECTION_PRESETS",
    "RETRY_BELOW_CONTRAST",
    "MAX_OPENINGS",
    "detection_preset",
    "DetectionParams",
    "Opening",
    "Detection",
    "detect_gap",
]

#: ``detect_gap`` runs ``fallback_flow`` also when the first opening stands
#: out by less than this depth contrast: a doubtful first answer usually
#: means the fast flow failed (large motion, weak texture), and the accurate
#: one settles it.
RETRY_BELOW_CONTRAST = CLEAR_DEPTH_CONTRAST

#: At most this many openings are refined and reported (the best scoring ones).
MAX_OPENINGS = 3


@dataclass(frozen=True)
class Opening:
    """One accepted opening.

    Attributes
    ----------
    mask : ndarray of bool, shape (H, W)
    depth_contrast : float
        Median depth proxy inside over that of its rim, minus one.
    confidence : float
        Calibrated probability that the opening is right
        (:func:`gapflyt.perception.confidence.confidence_from_evidence`).
    vehicle_fit_px : float or None
        Major semi-axis of the largest vehicle ellipse inside it, pixels at
        the analysis size (None when it is the only opening, which needs no ranking).
    evidence : OpeningEvidence or None
        What the confidence was computed from.
    """

    mask: np.ndarray
    depth_contrast: float
    confidence: float
    vehicle_fit_px: float | None
    evidence: OpeningEvidence | None = None

    def summary(self) -> dict:
        ys, xs = np.nonzero(self.mask)
        return {
            "area_px": int(xs.size),
            "centroid_xy": [float(xs.mean()), float(ys.mean())] if xs.size else None,
            "median_xy": [float(np.median(xs)), float(np.median(ys))] if xs.size else None,
            "contour_xy": np.round(contour_of(self.mask), 2).tolist(),
            "depth_contrast": round(float(self.depth_contrast), 4),
            "confidence": round(float(self.confidence), 4),
            "vehicle_fit_px": None if self.vehicle_fit_px is None else round(float(self.vehicle_fit_px), 3),
            "evidence": None if self.evidence is None else self.evidence.summary(),
        }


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
        The main opening O in the reference frame (all False when not found).
    contour : ndarray of float, shape (K, 2)
        The contour C of O as a closed polygon, (x, y) pixels.
    confidence : float
        In [0, 1]: the calibrated probability that O is right (0 when not found).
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
    openings : list of Opening
        Every accepted opening, the best vehicle fit first (``openings[0]``
        is `opening`); empty when not found.
    border_cut : BorderCut or None
        When the gap runs out of the image: its visible part, the borders it
        crosses and the direction to move (then `found` is False).
    notes : list of str
        What was left out and why (frames without motion or texture).
    dropped_frames : list of int
        1-based numbers of the scan frames left out of the stack.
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
    openings: list[Opening] = field(default_factory=list)
    border_cut: BorderCut | None = None
    notes: list[str] = field(default_factory=list)
    dropped_frames: list[int] = field(default_factory=list)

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
        """JSON-ready description (no images; strict JSON: no NaN or infinity)."""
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
            "evidence": self.openings[0].evidence.summary() if self.openings and self.openings[0].evidence else None,
            "openings": [o.summary() for o in self.openings],
            "border_cut": self.border_cut.summary() if self.border_cut is not None else None,
            "notes": list(self.notes),
            "dropped_frames": list(self.dropped_frames),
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
    """Detect the gaps seen in `reference` from the parallax in a scan (TS²P).

    When no opening is found with ``params.flow``, or the opening found
    stands out by less than :data:`RETRY_BELOW_CONTRAST`, the scan is
    analysed once more with ``params.fallback_flow`` (a slower, more
    accurate backend): most scans are settled by the fast flow, the hard ones
    (large motion, weak texture, repetitive texture) get the accurate one.
    The timings then cover both attempts.

    Parameters
    ----------
    reference : array_like, shape (H, W), (H, W, 1), (H, W, 3) or (H, W, 4)
        Reference frame in which the whole gap is visible, gray or colour
        (RGB and BGR give the same result: gray is the channels' mean).
    frames : sequence of array_like, same shapes
        The N ≥ 1 other scan frames; flow is computed from `reference` to
        each. Frames without motion (a duplicated video frame) or without
        texture are left out, with a note.
    params : DetectionParams, optional
        Flow backends, refinement and tuning (:data:`DETECTION_PRESETS` names
        a few); the defaults are scale-free.
    max_workers : int
        Threads for the N flow computations.

    Returns
    -------
    Detection
        ``found`` tells whether an opening was accepted; ``reason`` says why
        not (a gap cut by the image border names the border, and
        ``border_cut`` says where to move).

    Raises
    ------
    InvalidInputError
        `params` that is not a :class:`DetectionParams`, `frames` that is
        not a sequence of images, fewer than one scan frame, frames of
        different sizes, unreadable arrays, a textureless reference
        (:class:`~gapflyt.errors.NoTextureError`) or no motion in any frame
        (:class:`~gapflyt.errors.NoMotionError`).

    References
    ----------
    .. [1] GapFlyt (RA-L 2018), Sec. II "Gap Detection using TS²P".
    """
    if params is None:
        params = DetectionParams()
    elif not isinstance(params, DetectionParams):
        raise InvalidInputError(f"params must be a DetectionParams, got {type(params).__name__}")
    # The checked frames serve both attempts (they do not depend on the flow).
    scan, validate_ms = _checked_scan(reference, frames, params)
    first = _detect_once(scan, params.flow, params, max_workers, validate_ms)
    fallback = params.fallback_flow
    # A gap cut by the border is an answer: it is not traded for an opening elsewhere.
    doubtful = first.border_cut is None and (not first.found or first.depth_contrast < RETRY_BELOW_CONTRAST)
    if not doubtful or not fallback or fallback == params.flow:
        return first
    second = _detect_once(scan, fallback, params, max_workers, 0.0)
    # A doubtful opening is kept when the accurate flow finds nothing at all.
    chosen = second if second.found or second.border_cut is not None or not first.found else first
    chosen.timings_ms = {
        **chosen.timings_ms,
        "first_attempt": first.timings_ms["total"],
        "total": first.timings_ms["total"] + second.timings_ms["total"],
    }
    other = first if chosen is second else second
    chosen.params["other_attempt"] = {
        "flow": other.params["flow"], "found": other.found, "reason": other.reason,
        "depth_contrast": round(float(other.depth_contrast), 4),
    }
    return chosen


def _checked_scan(reference, frames, params: DetectionParams) -> tuple[ScanImages, float]:
    """:func:`~gapflyt.perception.frames.prepare_scan` of the scan for `params`, and the milliseconds it took."""
    t0 = time.perf_counter()
    scan = prepare_scan(
        reference, frames, min_texture=params.min_texture,
        analysis_short_side_px=params.analysis_short_side_px, flow_at_analysis_size=params.flow_at_analysis_size,
    )
    return scan, _ms_since(t0)


@dataclass(frozen=True)
class _Stack:
    """Output of the parallax stage, at the analysis size."""

    mean_magnitude: np.ndarray  # plain mean flow magnitude of all frames, analysis pixels
    medians: list[float]  # median flow magnitude of each frame, analysis pixels
    frames_used: list[int]  # frames kept in the stack
    depth_proxy: np.ndarray
    xi: np.ndarray
    flow_quality: float  # mean photometric weight of the stacked frames' flows, in [0, 1]


def _ms_since(t: float) -> float:
    return (time.perf_counter() - t) * 1e3


def _moving_frames(analysis: AnalysisScan, to_input_px: float, min_motion_px: float,
                   min_scan_motion_px: float) -> tuple[list[int], list[np.ndarray], list[float]]:
    """Indices of the frames whose median flow reaches `min_motion_px` input pixels, and the flow
    magnitude of every frame and its median, analysis pixels (the stack reuses them).

    Raises
    ------
    NoMotionError
        When no frame moved, or none by `min_scan_motion_px` analysis pixels.
    """
    magnitudes = [cv2.magnitude(f[..., 0], f[..., 1]) for f in analysis.flows]
    medians = [sampled_median(m) for m in magnitudes]
    check_motion(medians, to_input_px, min_motion_px)
    if max(medians) < min_scan_motion_px:
        raise NoMotionError(
            f"too little motion for the parallax to be trusted: the scan frames moved at most "
            f"{max(medians) * to_input_px:.2f} px ({max(medians):.2f} px of {min(analysis.shape)} on the short side "
            f"< {min_scan_motion_px}); the camera must translate further during the scan"
        )
    return [k for k, m in enumerate(medians) if m * to_input_px >= min_motion_px], magnitudes, medians


def _parallax_stage(analysis: AnalysisScan, params: DetectionParams, magnitudes: list[np.ndarray],
                    medians: list[float]) -> _Stack:
    """Frame selection, stacked relative inverse depth, depth proxy and Ξ (`magnitudes`, `medians`: of
    each of ``analysis.flows``, as :func:`~gapflyt.perception.parallax.stacked_flow_magnitude` gives them)."""
    mean_mag = mean_of_magnitudes(magnitudes)
    used, weights = select_frames(
        analysis.reference, analysis.frames, analysis.flows,
        min_relative_quality=params.min_relative_frame_quality, weighting=params.photometric_weighting,
    )
    if params.parallax_model == "lateral" and weights is None and len(used) == len(analysis.flows):
        parallax = mean_mag  # the paper's stack, already computed
    else:
        tensor = None
        if params.parallax_model == "translation":
            tensor = aperture_tensor(analysis.reference, TENSOR_SIGMA_FRACTION * analysis.diagonal_px)
        parallax = relative_inverse_depth([analysis.flows[k] for k in used], weights, params.parallax_model,
                                          tensor, params.aperture_weighting)
    sigma = max(0.0, params.smoothing_fraction * analysis.diagonal_px)
    depth_proxy = depth_proxy_from_flow(parallax, smoothing_px=sigma)
    quality = _flow_quality(analysis, used, weights)
    return _Stack(mean_mag, medians, used, depth_proxy, xi_from_depth_proxy(depth_proxy), quality)


def _flow_quality(analysis: AnalysisScan, used: list[int], weights) -> float:
    """Mean photometric weight of the stacked frames' flows: how well they map the reference onto each frame."""
    if weights is None:
        weights = [photometric_weights(analysis.reference, analysis.frames[k], analysis.flows[k]) for k in used]
    return float(np.mean([w.mean() for w in weights]))


def _refinement_inputs(scan: ScanImages, flows: list, analysis: AnalysisScan, params: DetectionParams):
    """(size, image, frames, flows, gray) at the size the refinement runs at; size is (w, h), gray is the
    channel mean of image when at hand (else None)."""
    if params.refine_at_analysis_size:
        ah, aw = analysis.shape
        image = resize_image(scan.reference_image, (aw, ah), cv2.INTER_AREA)
        return (aw, ah), image, analysis.frames, analysis.flows, None
    # Back to the flow's resolution, where refinement has the full images.
    fh, fw = scan.shape
    # At the input size the gray reference is the colour one's channel mean (resized, the two differ).
    gray = scan.reference if scan.scale == 1.0 else None
    return (fw, fh), scan.reference_image, scan.frames, flows, gray


def _refine(opening, image, frames, flows, stack: _Stack, params: DetectionParams, record: dict,
            upsampled: bool = False, gray: np.ndarray | None = None) -> np.ndarray:
    """O refined by ``params.refine_method`` on the stack's frames (the most moving ones when limited).

    `upsampled`: the frames were upsampled for the flow (``"auto"`` then trusts colour more); `gray`:
    the channel mean of `image`, when at hand.
    """
    method = params.refine_method
    if method == "auto":
        method = choose_refinement(opening, image, upsampled=upsampled)
    record.setdefault("refine_used", []).append(method)
    used = stack.frames_used
    if params.refine_max_frames is not None and len(used) > params.refine_max_frames:
        # The frames that moved most separate the two layers best.
        used = sorted(sorted(used, key=lambda k: -stack.medians[k])[: params.refine_max_frames])
    return refine_opening(
        opening, image, method=method, frames=[frames[k] for k in used], flows=[flows[k] for k in used],
        gray=gray,
    )


def _record(flow, params: DetectionParams, scan: ScanImages, analysis: AnalysisScan, stack: _Stack,
            numbers: list[int]) -> dict:
    """Every parameter used and the sizes the stages ran at, for ``Detection.params``."""
    values = params.record()
    return {
        **values,
        "flow": flow if isinstance(flow, str) else values["flow"],
        "n_frames": len(numbers),
        "frames_used": [numbers[k] for k in stack.frames_used],
        "image_size": list(scan.input_shape),
        "flow_size": list(scan.shape),
        "analysis_size": list(analysis.shape),
    }


@dataclass
class _Openings:
    """Openings after refinement, at the refinement's size, best candidate first."""

    masks: list[np.ndarray]
    unrefined: list[np.ndarray]
    contrasts: list[float]
    emptied: int = 0


def _final_openings(choice: CandidateChoice, scan: ScanImages, flows: list, analysis: AnalysisScan,
                    stack: _Stack, params: DetectionParams, record: dict) -> _Openings:
    """Each accepted opening joined with its enclosed blank far side, then refined.

    Refinement is not allowed to take away blank pixels: there the two walls
    cannot be told apart by the images, and the enclosure decided them.
    """
    result = _Openings([], [], [])
    if not choice.openings:
        return result
    ah, aw = analysis.shape
    size, image, frames, refine_flows, gray = _refinement_inputs(scan, flows, analysis, params)
    whole = None
    for mask, contrast in zip(choice.openings[:MAX_OPENINGS], choice.contrasts):
        # Near the opening the blank map is the whole image's: enough to keep the
        # opening's blank pixels and to see whether a blank far side can join it.
        untrusted, extended = untrusted_flow_near(analysis.reference, analysis.diagonal_px, mask), mask
        if may_extend(mask, untrusted):
            whole = untrusted_flow(analysis.reference, analysis.diagonal_px) if whole is None else whole
            untrusted = whole
            extended = extend_into_textureless(mask, untrusted, params.max_area_fraction * ah * aw,
                                               gray=analysis.reference)
        unrefined = resize_mask(extended, size)
        refined = unrefined
        if params.refine:
            refined = _refine(unrefined, image, frames, refine_flows, stack, params, record, scan.scale > 1.0,
                              gray)
            refined = refined | (unrefined & resize_mask(_kept_blank(mask, extended, untrusted, analysis), size))
            # The wall is one occluder around the opening: what the refined
            # opening encloses is seen through it, not a floating piece of wall.
            refined = fill_holes(refined)
        if not refined.any():
            result.emptied += 1
            continue
        result.masks.append(refined)
        result.unrefined.append(unrefined)
        result.contrasts.append(contrast)
    return result


def _kept_blank(mask: np.ndarray, extended: np.ndarray, untrusted: np.ndarray, analysis: AnalysisScan
                ) -> np.ndarray:
    """Bool (h, w) at the analysis size: the pixels of the opening that refinement may not take away.

    Always the blank (:func:`untrusted_flow`) ones. When a blank far side
    joined the opening (`extended` differs from the flow's `mask`), also
    what the enclosure added and every pixel blank at its own scale
    (:func:`blank_pixels`): such a pixel shows none of the textured wall,
    and behind a blank far side the photometric test has nothing to weigh
    there.
    """
    if extended is mask:
        return untrusted
    return untrusted | (extended & ~mask) | blank_pixels(analysis.reference)


def _maps(stack: _Stack, analysis: AnalysisScan, input_shape, to_input_px: float):
    """(xi, depth_proxy, mean flow magnitude) at the input size."""
    h, w = input_shape
    # Ξ is a gradient per analysis pixel: rescale it to per input pixel.
    xi = resize_image(stack.xi, (w, h), cv2.INTER_LINEAR) * np.float32(analysis.shape[1] / w)
    depth_proxy = resize_image(stack.depth_proxy, (w, h), cv2.INTER_LINEAR)
    magnitude = resize_image(stack.mean_magnitude, (w, h), cv2.INTER_LINEAR) * np.float32(to_input_px)
    return xi, depth_proxy, magnitude


def _scan_evidence(analysis: AnalysisScan, stack: _Stack, params: DetectionParams) -> dict:
    """The evidence every opening of the scan shares (:class:`OpeningEvidence` less contrast and area)."""
    return {
        "motion_px": max(stack.medians[k] for k in stack.frames_used),
        "texture": texture_level(analysis.reference, params.analysis_short_side_px),
        "n_frames": len(stack.frames_used),
        "flow_quality": stack.flow_quality,
    }


def _outcome(choice: CandidateChoice, found: _Openings, input_shape, scan_evidence: dict
             ) -> tuple[list[Opening], list, BorderCut | None, str]:
    """(ranked openings, their unrefined masks, border cut, reason) at the input size."""
    h, w = input_shape
    masks = [resize_mask(m, (w, h)) for m in found.masks]
    # An opening of a few refinement pixels can vanish at a smaller input size: it is no opening there.
    kept = [k for k, m in enumerate(masks) if m.any()]
    emptied = found.emptied + len(masks) - len(kept)
    masks, contrasts = [masks[k] for k in kept], [found.contrasts[k] for k in kept]
    unrefined_masks = [found.unrefined[k] for k in kept]
    order, fits = rank_openings(masks) if masks else ([], [])
    evidence = [OpeningEvidence(depth_contrast=float(c), area_fraction=float(m.mean()), n_openings=len(masks),
                                **scan_evidence) for m, c in zip(masks, contrasts)]
    openings = [Opening(masks[k], contrasts[k], confidence_from_evidence(evidence[k]), fits[k], evidence[k])
                for k in order]
    unrefined = [resize_mask(unrefined_masks[k], (w, h)) for k in order]
    cut = None
    if choice.border_cut is not None:
        cut_area = np.count_nonzero(choice.border_cut)
        # A gap that runs out of the image is never traded for a smaller,
        # doubtful opening elsewhere; a clear opening fully in view is flown
        # through (the far side seen past the wall's edge also runs out of the image).
        clear = [np.count_nonzero(o) for o, c in zip(choice.openings, choice.contrasts) if c >= CLEAR_DEPTH_CONTRAST]
        if not clear and (not choice.openings or cut_area > max(np.count_nonzero(o) for o in choice.openings)):
            cut = border_cut_of(resize_mask(choice.border_cut, (w, h)), choice.border_contrast)
    if cut is not None:
        return [], [], cut, cut.reason
    if openings:
        return openings, unrefined, None, ""
    if emptied:
        return [], [], None, "the boundary refinement left no pixel of the opening"
    return [], [], None, choice.reason


def _detect_once(scan: ScanImages, flow, params: DetectionParams, max_workers: int, validate_ms: float) -> Detection:
    """One TS²P analysis of the checked scan with the backend `flow` (see :func:`detect_gap`); `validate_ms`:
    the time its checks took (counted in the total)."""
    timings: dict[str, float] = {"validate": validate_ms}
    t0 = t = time.perf_counter()
    flows = scan_flows(scan.reference, scan.frames, flow=flow, max_workers=max_workers, chain=params.chain_flows,
                       shifts_px=scan.shifts_px)
    if params.wall_plane_flow and isinstance(flow, str):
        # At the flow's size: the refinement reads these flows too, and averaging a wrong
        # vector into a right one at the analysis size hides it (130 against 132 of 150).
        flows = wall_consistent_flows(scan.reference, scan.frames, flows)
    timings["flow"] = _ms_since(t)

    t = time.perf_counter()
    analysis = at_analysis_size(scan.reference, scan.frames, flows, params.analysis_short_side_px)
    # Flow magnitudes in input pixels (the flow ran rescaled, the analysis shrunk).
    to_input_px = 1.0 / (scan.scale * analysis.shrink)
    moving, magnitudes, medians = _moving_frames(analysis, to_input_px, params.min_motion_px,
                                                 params.min_scan_motion_px)
    notes = list(scan.notes) + [f"scan frame {scan.frame_numbers[k]} left out: no motion against the reference"
                                for k in range(len(flows)) if k not in moving]
    numbers = [scan.frame_numbers[k] for k in moving]
    scan = replace(scan, frames=[scan.frames[k] for k in moving], frame_numbers=numbers,
                   shifts_px=scan.shifts_px[moving])
    flows = [flows[k] for k in moving]
    analysis = replace(analysis, frames=[analysis.frames[k] for k in moving],
                       flows=[analysis.flows[k] for k in moving])
    stack = _parallax_stage(analysis, params, [magnitudes[k] for k in moving], [medians[k] for k in moving])
    timings["xi"] = _ms_since(t)

    t = time.perf_counter()
    choice = choose_opening(stack.depth_proxy, stack.xi, params, analysis.diagonal_px, upsampled=scan.scale > 1.0)
    timings["morphology"] = _ms_since(t)

    record = _record(flow, params, scan, analysis, stack, numbers)
    t = time.perf_counter()
    found = _final_openings(choice, scan, flows, analysis, stack, params, record)
    timings["refine"] = _ms_since(t)
    openings, unrefined, cut, reason = _outcome(choice, found, scan.input_shape,
                                                _scan_evidence(analysis, stack, params))
    timings["total"] = validate_ms + _ms_since(t0)
    h, w = scan.input_shape
    empty = np.zeros((h, w), bool)
    main = openings[0] if openings else None
    xi, depth_proxy, magnitude = _maps(stack, analysis, scan.input_shape, to_input_px)
    return Detection(
        found=main is not None, reason=reason, opening=main.mask if main else empty,
        contour=contour_of(main.mask) if main else np.zeros((0, 2)),
        confidence=main.confidence if main else 0.0,
        depth_contrast=main.depth_contrast if main else choice.depth_contrast,
        xi=xi, depth_proxy=depth_proxy, mean_flow_magnitude=magnitude,
        unrefined_opening=unrefined[0] if main else empty, timings_ms=timings, params=record,
        openings=openings, border_cut=cut, notes=notes,
        dropped_frames=sorted(set(range(1, scan.n_given + 1)) - set(numbers)),
    )
