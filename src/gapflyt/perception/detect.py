"""TS²P gap detection: Temporally Stacked Spatial Parallax (paper Sec. II).

While the camera translates with Ω ≈ 0 and little forward motion, the flow
magnitude at a pixel is proportional to the inverse depth of the surface seen
there. Stacking (averaging) the magnitudes of the flows from one reference
frame to N scan frames reduces the flow noise by √N; inverting the stack gives
an image that is proportional to depth, and its spatial derivative Ξ is large
exactly on the contour of the gap, where the depth jumps from the foreground
wall to the background.

The pipeline of :func:`detect_gap` is

1. dense flow from the reference to each scan frame (:mod:`gapflyt.flow`),
2. mean of the flow magnitudes, inverted and normalised (``depth_proxy``),
3. Ξ, the gradient magnitude of the depth proxy,
4. Canny edges of the depth proxy (whose gradient is Ξ), closed with a
   circular kernel, holes filled, thin edge remnants removed by an opening,
5. candidate blobs rejected when they touch the image border (the whole gap
   must be in view), are too small or too large, not solid enough, or not
   farther than the ring of wall around them,
6. the best candidate becomes the opening O, optionally refined with the
   reference image (:mod:`gapflyt.refine`).

Every size in pixels is a fraction of the image diagonal, so the same defaults
work from 384×576 down to 32×48.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, fields
from functools import lru_cache
from types import MappingProxyType

import cv2
import numpy as np

from gapflyt._shared.imaging import image_median, image_percentile
from gapflyt._shared.validation import as_gray_uint8, check_same_shape
from gapflyt.errors import InvalidInputError, NoMotionError, NoTextureError
from gapflyt.flow.backends import DEFAULT_FLOW_METHOD, compute_flow
from gapflyt.geometry.morphology import (
    disk,
    fill_holes,
    radius_from_fraction,
    signed_distance,
)
from gapflyt.perception.parallax import inverse_depth_from_flows, photometric_weights
from gapflyt.perception.refine import DEFAULT_REFINE_METHOD

#: Backend of detect_gap's second attempt when the first finds no opening.
DEFAULT_FALLBACK_FLOW = "dis-medium"

__all__ = [
    "DEFAULT_FALLBACK_FLOW",
    "DETECTION_PRESETS",
    "detection_preset",
    "DetectionParams",
    "Detection",
    "detect_gap",
    "scan_flows",
    "stacked_flow_magnitude",
    "depth_proxy_from_flow",
    "xi_from_depth_proxy",
]


@dataclass(frozen=True)
class DetectionParams:
    """Tunable parameters of TS²P; pixel sizes are fractions of the image diagonal.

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
        False for none, or a method name of
        :func:`gapflyt.perception.refine.refine_opening`.
    smoothing_fraction : float
        Standard deviation of the Gaussian applied to the depth proxy before
        differentiation, as a fraction of the image diagonal.
    canny_low, canny_high : float
        Canny hysteresis thresholds as fractions of the strongest gradients of
        the depth proxy (99.7th percentile), so that they depend neither on
        the scene's depths nor on how much the flow smears the discontinuity.
    close_radius_fraction : float
        Radius of the circular kernel closing gaps in the edge map.
    open_radius_fraction : float
        Radius of the circular kernel removing thin edge remnants after the
        hole filling.
    min_area_fraction, max_area_fraction : float
        Accepted candidate area, as fractions of the image area.
    min_solidity : float
        Smallest accepted ratio of candidate area to its convex hull's area.
    min_depth_contrast : float
        Smallest accepted ratio of the depth proxy inside the candidate to the
        depth proxy in the ring of wall around it, minus one (0.15 means the
        inside must look at least 15 % farther than its rim).
    border_margin_px : int
        A candidate touching this band along the image border is rejected.
    min_motion_px : float
        Median flow magnitude below which a frame is said to show no motion.
    min_texture : float
        Smallest accepted standard deviation of the reference frame's
        Laplacian (gray levels); below it the frame is called textureless.
    analysis_short_side_px : int
        Ξ and the candidate search run at this shorter image side. Smaller
        frames are upsampled to it before the flow (its patch size is fixed
        in pixels, and at 32×48 a patch would cover the whole gap); larger
        ones keep their flow at full size for the boundary refinement, while
        Ξ is computed on the flow reduced to this size (the flow holds no
        finer depth detail, and the candidate search is 4× cheaper at half
        size). Results come back at the input size.
    parallax_model : {"translation", "lateral"}
        How relative inverse depth is read off the flow: "translation"
        estimates the scan's translation (its FOE) and divides its field
        out, so that forward drift does not read as depth; "lateral" is the
        paper's plain flow magnitude (a purely sideways scan).
    level_fractions : tuple of float
        Besides Ξ's edges, candidates are the blobs of the depth proxy above
        ``1 + f · span`` for each f (span: from the wall to the far side).
    upsampled_level_fractions : tuple of float
        Further levels for frames upsampled to `analysis_short_side_px`.
        The flow smears the depth step into the farther layer (its patches
        next to the edge follow the occluding wall), so the step's midpoint
        lies inside the true opening. At full size that strip is a few
        pixels, which refinement recovers; in upsampled frames the patches
        span 2-4 input pixels, a quarter of a small gap's area, and the low
        level recovers it (48×72: DR 0.73 → 0.89). At full size the low
        level would take in wall around the gap instead.
    refine_at_analysis_size : bool
        Refine the boundary at the analysis size instead of the flow's size.
    photometric_weighting : bool
        Weight each frame's flow per pixel by how well it explains the
        reference (brightness constancy), so that occlusions and flow
        failures count less in the stack.
    min_relative_frame_quality : float
        Frames whose mean photometric weight is below this share of the best
        frame's are left out of the stack.
    refine_max_frames : int or None
        Use at most this many scan frames (those with the largest motion) in
        the motion-based refinement; None uses all.
    flow_at_analysis_size : bool
        Run the flow itself on frames reduced to `analysis_short_side_px`
        (the fast preset): at 384×576 a quarter of the pixels, at the price
        of the full-size flow's detail at the boundary for the refinement.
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

    def __post_init__(self):
        if not isinstance(self.flow, str) and not callable(getattr(self.flow, "calc", None)):
            raise InvalidInputError(
                f"flow must be a flow method name or an object with a calc(gray0, gray1) method, "
                f"got {type(self.flow).__name__}"
            )
        if self.parallax_model not in ("translation", "lateral"):
            raise InvalidInputError(f"unknown parallax_model {self.parallax_model!r}; valid: translation, lateral")
        if self.refine_max_frames is not None and int(self.refine_max_frames) < 1:
            raise InvalidInputError(f"refine_max_frames must be >= 1 or None, got {self.refine_max_frames!r}")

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


@lru_cache(maxsize=4)
def _flow_pool(workers: int) -> ThreadPoolExecutor:
    # Kept for the life of the process: its threads keep their flow backends
    # (and the backends their buffers) from one detection to the next, which
    # a pool made per call would rebuild every time.
    return ThreadPoolExecutor(max_workers=workers, thread_name_prefix="gapflyt-flow")


def scan_flows(
    reference: np.ndarray,
    frames: Sequence[np.ndarray],
    flow: str = DEFAULT_FLOW_METHOD,
    max_workers: int = 2,
) -> list[np.ndarray]:
    """Dense flow from `reference` to each of `frames`, float32 (H, W, 2) each.

    The flows are computed in `max_workers` threads (OpenCV releases the GIL).
    """
    if max_workers > 1 and len(frames) > 1:
        pool = _flow_pool(min(max_workers, len(frames)))
        return list(pool.map(lambda f: compute_flow(reference, f, method=flow), frames))
    return [compute_flow(reference, f, method=flow) for f in frames]


def stacked_flow_magnitude(
    flows: Sequence[np.ndarray], weights: Sequence[np.ndarray] | None = None
) -> tuple[np.ndarray, list[float]]:
    """Mean flow magnitude over the scan frames (the "temporal stack").

    Parameters
    ----------
    flows : sequence of ndarray of float32, shape (H, W, 2)
        Flow from the reference frame to each scan frame, pixels.
    weights : sequence of ndarray of float32, shape (H, W), optional
        Per-pixel weight of each frame; the plain mean when omitted.

    Returns
    -------
    mean_magnitude : ndarray of float32, shape (H, W)
        Pixels, averaged over the frames.
    median_magnitudes : list of float
        Median flow magnitude of each frame, pixels (a motion check).
    """
    mags = [cv2.magnitude(f[..., 0], f[..., 1]) for f in flows]
    if weights is None:
        stack = np.mean(mags, axis=0, dtype=np.float32)
    else:
        stack = (sum(w * m for w, m in zip(weights, mags)) / np.maximum(sum(weights), 1e-6)).astype(np.float32)
    return stack, [image_median(m) for m in mags]


def depth_proxy_from_flow(mean_magnitude: np.ndarray, smoothing_px: float = 0.0) -> np.ndarray:
    """Inverse stacked flow magnitude, normalised so the dominant (near) wall is 1.

    Under the scan's pure translation, flow magnitude is ∝ 1/Z, so its inverse
    is ∝ Z. Normalising by the median keeps thresholds independent of the
    scan's baseline and the scene's scale.

    Parameters
    ----------
    mean_magnitude : ndarray of float32, shape (H, W)
        Stacked flow magnitude, pixels.
    smoothing_px : float
        Gaussian sigma applied before inversion, pixels (0 for none).

    Returns
    -------
    depth_proxy : ndarray of float32, shape (H, W)
    """
    mag = mean_magnitude.astype(np.float32)
    if smoothing_px > 0:
        mag = cv2.GaussianBlur(mag, (0, 0), smoothing_px)
    median = image_median(mag)
    # Floor at a small share of the median so that flow dropouts do not
    # become infinitely far points.
    floor = max(0.05 * median, 1e-3)
    proxy = median / np.maximum(mag, floor)
    return proxy.astype(np.float32)


def xi_from_depth_proxy(depth_proxy: np.ndarray) -> np.ndarray:
    """Ξ = |∇ depth_proxy| with Sobel derivatives (paper Sec. II), float32 (H, W)."""
    gx = cv2.Sobel(depth_proxy, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    gy = cv2.Sobel(depth_proxy, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    return cv2.magnitude(gx, gy)


def _check_texture(gray: np.ndarray, min_texture: float, name: str) -> None:
    lap = cv2.Laplacian(gray, cv2.CV_32F)
    if float(lap.std()) < min_texture:
        raise NoTextureError(
            f"{name} has almost no texture (Laplacian std {lap.std():.2f} < {min_texture}); "
            "optical flow cannot measure parallax on a blank surface"
        )


def _far_side_span(depth_proxy: np.ndarray) -> float:
    """How far the farthest depth level (99.5th percentile) lies above the wall's 1."""
    return max(image_percentile(depth_proxy, 99.5) - 1.0, 1e-3)


def _candidate_masks(
    depth_proxy: np.ndarray, xi: np.ndarray, span: float, params: DetectionParams, diag: float
):
    """Edges of the depth proxy → closed → filled → opened → labelled blobs."""
    # Canny works on 8-bit images: map [1 - span/4, 1 + span] to [0, 255] so the
    # thresholds are fractions of the fore/background contrast.
    lo = 1.0 - 0.25 * span
    img8 = np.clip((depth_proxy - lo) / (1.25 * span) * 255.0, 0, 255).astype(np.uint8)
    # Canny's thresholds are on the Sobel gradient of that image. The smear of
    # the flow across the discontinuity sets how steep the step is, so the
    # thresholds are shares of the steepest gradients actually present.
    # Ξ is the depth proxy's Sobel gradient scaled by 1/8; Canny's Sobel on the
    # 8-bit image sees it multiplied by 8 and by the mapping's gain.
    strongest = image_percentile(xi, 99.7) * 8.0 * 255.0 / (1.25 * span)
    edges = cv2.Canny(
        img8,
        max(params.canny_low * strongest, 4.0),
        max(params.canny_high * strongest, 8.0),
        apertureSize=3,
        L2gradient=True,
    )
    close_r = radius_from_fraction(params.close_radius_fraction, diag)
    closed = cv2.morphologyEx(edges, cv2.MORPH_CLOSE, disk(close_r))
    filled = fill_holes(closed > 0)
    # The filled region includes the edge band itself; only keep what is
    # enclosed, then remove the thin band that Canny/closing drew.
    interior = filled & ~(closed > 0)
    open_r = radius_from_fraction(params.open_radius_fraction, diag)
    interior = cv2.morphologyEx(interior.astype(np.uint8), cv2.MORPH_OPEN, disk(open_r))
    n_labels, labels, stats, _ = cv2.connectedComponentsWithStats(interior, connectivity=8)
    # The edge interior lies inside the edge band: grow it back to the band's middle.
    grow = radius_from_fraction(params.close_radius_fraction, diag) // 2 + 1
    return labels, n_labels, stats, grow


def _level_candidates(depth_proxy: np.ndarray, fraction: float, span: float, params: DetectionParams, diag: float):
    """Blobs of the depth proxy above 1 + `fraction` of its far-side span.

    Thresholding the depth proxy is the region-based dual of the edge
    pipeline: where Ξ's edges break up (small images, low texture behind the
    gap), the level set at the middle of the depth step still closes around
    the opening, and it lies on the step's midpoint, the contour itself.
    """
    level = 1.0 + fraction * span
    above = (depth_proxy > level).astype(np.uint8)
    open_r = radius_from_fraction(params.open_radius_fraction, diag)
    above = cv2.morphologyEx(above, cv2.MORPH_OPEN, disk(open_r))
    n_labels, labels, stats, _ = cv2.connectedComponentsWithStats(above, connectivity=8)
    return labels, n_labels, stats, 0


def _score_candidate(
    labels: np.ndarray,
    label: int,
    stats_row: np.ndarray,
    depth_proxy: np.ndarray,
    params: DetectionParams,
    diag: float,
) -> tuple[float, float, str]:
    """(score, depth_contrast, rejection reason or '') for one candidate blob."""
    h, w = labels.shape
    x, y, bw, bh, area = (int(v) for v in stats_row)
    img_area = h * w
    if area < params.min_area_fraction * img_area:
        return 0.0, 0.0, "too small"
    if area > params.max_area_fraction * img_area:
        return 0.0, 0.0, "too large"
    m = params.border_margin_px
    if x < m or y < m or x + bw > w - m or y + bh > h - m:
        return 0.0, 0.0, "touches the image border (gap not fully in view)"
    eq_radius = np.sqrt(area / np.pi)
    ring_r = int(max(2, round(0.02 * diag), round(0.25 * eq_radius)))
    rows = slice(max(0, y - ring_r - 3), min(h, y + bh + ring_r + 3))
    cols = slice(max(0, x - ring_r - 3), min(w, x + bw + ring_r + 3))
    blob = labels[rows, cols] == label
    contours, _ = cv2.findContours(blob.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    hull_area = cv2.contourArea(cv2.convexHull(np.vstack(contours)))
    solidity = area / max(hull_area, 1.0)
    if solidity < params.min_solidity:
        return 0.0, 0.0, f"not solid enough ({solidity:.2f})"
    sd = signed_distance(blob)
    ring = (sd <= -2) & (sd > -(ring_r + 2))
    core = sd > 0.3 * eq_radius
    inside = core if core.sum() >= 0.1 * area else blob
    proxy = depth_proxy[rows, cols]
    inside_level = float(np.median(proxy[inside]))
    rim_level = float(np.median(proxy[ring]))
    contrast = inside_level / max(rim_level, 1e-6) - 1.0
    if contrast < params.min_depth_contrast:
        return 0.0, contrast, f"not farther than its rim (contrast {contrast:.2f})"
    # Prefer large, solid, clearly farther blobs.
    score = contrast * solidity * np.sqrt(area / img_area)
    return float(score), float(contrast), ""


def _resized(img: np.ndarray, size: tuple[int, int], interpolation: int) -> np.ndarray:
    """`img` at `size` (width, height); the same array when it already is."""
    if img.shape[1] == size[0] and img.shape[0] == size[1]:
        return img
    return cv2.resize(np.ascontiguousarray(img), size, interpolation=interpolation)


def _resized_mask(mask: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A bool mask at `size` (width, height), by area/linear resampling and a 0.5 threshold."""
    if mask.shape[1] == size[0] and mask.shape[0] == size[1]:
        return mask
    shrinking = size[0] < mask.shape[1]
    resampled = cv2.resize(mask.astype(np.float32), size, interpolation=cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR)
    return resampled >= 0.5


def contour_of(mask: np.ndarray) -> np.ndarray:
    """Outer contour of the largest blob of `mask`, float (K, 2) (x, y) pixels."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2), np.float64)
    biggest = max(contours, key=cv2.contourArea)
    return biggest[:, 0, :].astype(np.float64)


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
        reference (:class:`NoTextureError`) or no motion between the frames
        (:class:`NoMotionError`).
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


def _detect_once(reference, frames, flow, params: DetectionParams, max_workers) -> Detection:
    """One TS²P analysis of the scan with the backend `flow` (see :func:`detect_gap`)."""
    from gapflyt.perception.refine import choose_refinement, refine_opening

    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if isinstance(frames, np.ndarray) and frames.ndim in (2, 3) and frames.dtype != object:
        if frames.ndim == 2 or (frames.ndim == 3 and frames.shape[2] in (3, 4)):
            frames = [frames]
    frames = list(frames)
    if len(frames) < 1:
        raise InvalidInputError(
            "TS²P needs at least two images: a reference frame and one or more scan frames"
        )
    ref_gray = as_gray_uint8(reference, "reference frame")
    grays = [as_gray_uint8(f, f"scan frame {i + 1}") for i, f in enumerate(frames)]
    check_same_shape([ref_gray, *grays], ["reference frame"] + [f"scan frame {i + 1}" for i in range(len(grays))])
    _check_texture(ref_gray, params.min_texture, "reference frame")
    ref_arr = np.asarray(reference)
    # GrabCut uses colour when there is any; the other stages work on gray.
    ref_image = ref_arr[..., :3] if ref_arr.ndim == 3 and ref_arr.dtype == np.uint8 else ref_gray
    h, w = ref_gray.shape
    # Flow runs at the input size, or upsampled to `analysis_short_side_px`
    # for small inputs (the flow's patch size is fixed in pixels and would
    # span the whole gap). Ξ and the candidate search run at exactly that
    # short side: the flow holds no finer depth detail (DIS's finest level is
    # half the input), and every pixel size there is a share of the diagonal.
    # `upsample` is the flow's scale: > 1 for small inputs, < 1 when the flow
    # runs at the analysis size (`flow_at_analysis_size`), else 1.
    upsample = max(1.0, params.analysis_short_side_px / min(h, w))
    if params.flow_at_analysis_size and min(h, w) > params.analysis_short_side_px:
        upsample = params.analysis_short_side_px / min(h, w)
    if upsample != 1.0:
        size = (int(round(w * upsample)), int(round(h * upsample)))
        interpolation = cv2.INTER_LINEAR if upsample > 1.0 else cv2.INTER_AREA
        ref_gray = _resized(ref_gray, size, interpolation)
        grays = [_resized(g, size, interpolation) for g in grays]
        ref_image = _resized(ref_image, size, interpolation)
    fh, fw = ref_gray.shape
    timings["validate"] = (time.perf_counter() - t0) * 1e3

    t = time.perf_counter()
    flows = scan_flows(ref_gray, grays, flow=flow, max_workers=max_workers)
    timings["flow"] = (time.perf_counter() - t) * 1e3

    t = time.perf_counter()
    shrink = min(1.0, params.analysis_short_side_px / min(fh, fw))
    if shrink < 1.0:
        size = (int(round(fw * shrink)), int(round(fh * shrink)))
        a_ref = _resized(ref_gray, size, cv2.INTER_AREA)
        a_grays = [_resized(g, size, cv2.INTER_AREA) for g in grays]
        a_flows = [_resized(f, size, cv2.INTER_AREA) * np.float32(shrink) for f in flows]
    else:
        a_ref, a_grays, a_flows = ref_gray, grays, flows
    mean_mag, medians = stacked_flow_magnitude(a_flows)
    # Flow magnitudes in input pixels (the flow ran upsampled, the analysis shrunk).
    to_input_px = 1.0 / (upsample * shrink)
    if max(medians) * to_input_px < params.min_motion_px:
        raise NoMotionError(
            f"no motion between the reference and the scan frames (median flow "
            f"{max(medians) * to_input_px:.3f} px < {params.min_motion_px} px): the camera must translate "
            "during the scan"
        )
    ah, aw = a_ref.shape
    diag = float(np.hypot(ah, aw))
    sigma = max(0.0, params.smoothing_fraction * diag)
    weights = None
    frames_used = list(range(len(grays)))
    if params.photometric_weighting or params.min_relative_frame_quality > 0:
        weights = [photometric_weights(a_ref, g, f) for g, f in zip(a_grays, a_flows)]
        quality = [float(wk.mean()) for wk in weights]
        # A frame whose flow fails over much of the image (too large a
        # displacement, motion blur) would only add noise to the stack.
        best_quality = max(quality)
        frames_used = [k for k, q in enumerate(quality) if q >= params.min_relative_frame_quality * best_quality]
        weights = [weights[k] for k in frames_used] if params.photometric_weighting else None
    a_flows_all = a_flows
    a_flows = [a_flows[k] for k in frames_used]
    if params.parallax_model == "translation":
        parallax, _, _ = inverse_depth_from_flows(a_flows, weights)
    elif weights is None and len(a_flows) == len(a_flows_all):
        parallax = mean_mag  # the paper's stack, already computed for the motion check
    else:
        parallax = stacked_flow_magnitude(a_flows, weights)[0]
    depth_proxy = depth_proxy_from_flow(parallax, smoothing_px=sigma)
    xi = xi_from_depth_proxy(depth_proxy)
    timings["xi"] = (time.perf_counter() - t) * 1e3

    t = time.perf_counter()
    span = _far_side_span(depth_proxy)
    sources = [_candidate_masks(depth_proxy, xi, span, params, diag)]
    levels = params.level_fractions + (params.upsampled_level_fractions if upsample > 1.0 else ())
    sources += [_level_candidates(depth_proxy, f, span, params, diag) for f in levels]
    best, best_score, best_contrast = None, 0.0, 0.0
    reasons: dict[str, int] = {}
    for labels, n_labels, stats, grow in sources:
        for lab in range(1, n_labels):
            score, contrast, why = _score_candidate(labels, lab, stats[lab], depth_proxy, params, diag)
            if why:
                key = why.split(" (")[0]
                reasons[key] = reasons.get(key, 0) + 1
                continue
            if score > best_score:
                best, best_score, best_contrast = (labels, lab, grow), score, contrast
    timings["morphology"] = (time.perf_counter() - t) * 1e3

    record = {
        **params.record(),
        "flow": flow if isinstance(flow, str) else params.record()["flow"],
        "n_frames": len(frames),
        "frames_used": [k + 1 for k in frames_used],
        "image_size": [h, w],
        "flow_size": [fh, fw],
        "analysis_size": [ah, aw],
    }
    # Ξ is a gradient per analysis pixel: rescale it to per input pixel.
    analysis_per_input = aw / w
    xi_out = _resized(xi, (w, h), cv2.INTER_LINEAR) * np.float32(analysis_per_input)
    proxy_out = _resized(depth_proxy, (w, h), cv2.INTER_LINEAR)
    mag_out = _resized(mean_mag, (w, h), cv2.INTER_LINEAR) * np.float32(to_input_px)
    if best is None:
        if reasons:
            detail = ", ".join(f"{n} {k}" for k, n in sorted(reasons.items(), key=lambda kv: -kv[1]))
            reason = f"no candidate opening passed the checks: {detail}"
        else:
            reason = "no closed depth discontinuity found in Ξ"
        timings["total"] = (time.perf_counter() - t0) * 1e3
        empty = np.zeros((h, w), bool)
        return Detection(
            found=False, reason=reason, opening=empty, contour=np.zeros((0, 2)),
            confidence=0.0, depth_contrast=best_contrast, xi=xi_out, depth_proxy=proxy_out,
            mean_flow_magnitude=mag_out, unrefined_opening=empty, timings_ms=timings, params=record,
        )

    labels, lab, grow = best
    opening = fill_holes(cv2.dilate((labels == lab).astype(np.uint8), disk(grow)) > 0)
    if params.refine_at_analysis_size:
        refine_image = _resized(ref_image, (aw, ah), cv2.INTER_AREA)
        refine_frames, refine_flows = a_grays, a_flows_all
    else:
        # Back to the flow's resolution, where refinement has the full images.
        opening = _resized_mask(opening, (fw, fh))
        refine_image, refine_frames, refine_flows = ref_image, grays, flows
    unrefined = opening

    if params.refine:
        t = time.perf_counter()
        method = params.refine_method
        if method == "auto":
            method = choose_refinement(opening, refine_image)
        record["refine_used"] = method
        used = frames_used
        if params.refine_max_frames is not None and len(used) > params.refine_max_frames:
            # The frames that moved most separate the two layers best.
            used = sorted(sorted(used, key=lambda k: -medians[k])[: params.refine_max_frames])
        opening = refine_opening(
            opening, refine_image, method=method,
            frames=[refine_frames[k] for k in used], flows=[refine_flows[k] for k in used],
        )
        timings["refine"] = (time.perf_counter() - t) * 1e3

    opening = _resized_mask(opening, (w, h))
    unrefined = _resized_mask(unrefined, (w, h))
    confidence = float(1.0 - np.exp(-best_contrast / 0.3))
    timings["total"] = (time.perf_counter() - t0) * 1e3
    return Detection(
        found=True, reason="", opening=opening, contour=contour_of(opening),
        confidence=confidence, depth_contrast=best_contrast, xi=xi_out, depth_proxy=proxy_out,
        mean_flow_magnitude=mag_out, unrefined_opening=unrefined, timings_ms=timings, params=record,
    )
