"""TS²P's input stage: checked scan frames at the flow's size, resizing, frame selection.

The flow runs at the input size, or upsampled to the analysis size for small
inputs (a flow's patch size is fixed in pixels, and at 32×48 one patch would
span the whole gap), or reduced to it on request (the fast preset). Results
are brought back to the input size with :func:`resize_image` and
:func:`resize_mask`.

References
----------
.. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
   "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
   For Quadrotor Flight", IEEE RA-L 2018, Sec. II "Gap Detection using
   TS²P" (a reference frame in which the whole gap is visible and N scan
   frames).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from gapflyt._shared.limits import check_image_size
from gapflyt._shared.validation import as_gray_uint8, check_same_shape
from gapflyt.errors import InvalidInputError, NoTextureError
from gapflyt.perception.parallax import photometric_weights

__all__ = [
    "ScanImages", "frame_list", "channel_mean_gray", "as_scan_image", "texture_level", "check_texture",
    "EXPOSURE_QUANTILES_PCT", "EXPOSURE_FIT_SHORT_SIDE_PX", "MIN_EXPOSURE_LEVEL", "MIN_GAIN_CONSISTENCY", "MIN_MATCHED_FLOW_QUALITY", "match_exposure",
    "match_exposure_and_shift", "exposure_fit_copy", "flow_scale", "prepare_scan", "resize_image", "resize_mask", "select_frames",
]


@dataclass(frozen=True)
class ScanImages:
    """The checked scan, at the size its flow runs at.

    Attributes
    ----------
    reference : ndarray of uint8, shape (h, w)
        Gray reference frame.
    frames : list of ndarray of uint8, shape (h, w)
        Gray scan frames, in the order given.
    reference_image : ndarray of uint8, shape (h, w) or (h, w, 3)
        The reference in colour when it came in colour (for GrabCut), else gray.
    input_shape : (int, int)
        (H, W) of the frames given, pixels.
    scale : float
        Flow size over input size: > 1 for upsampled small inputs, < 1 when
        the flow runs at the analysis size, else 1.
    frame_numbers : list of int
        1-based number, among the frames given, of each of `frames`.
    n_given : int
        How many scan frames were given.
    notes : list of str
        Frames left out and why.
    shifts_px : ndarray of float, shape (len(frames), 2)
        Dominant shift (dx, dy) of each of `frames` from the reference, flow
        pixels: the phase correlation the exposure fit measures anyway
        (:func:`match_exposure`), which orders the chained flows.
    """

    reference: np.ndarray
    frames: list[np.ndarray]
    reference_image: np.ndarray
    input_shape: tuple[int, int]
    scale: float
    frame_numbers: list[int]
    n_given: int
    notes: list[str]
    shifts_px: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        """(h, w) of the flow's frames, pixels."""
        return self.reference.shape


def frame_list(frames) -> list:
    """`frames` as a list; a single image array counts as one frame.

    Raises
    ------
    InvalidInputError
        For no frame at all.
    """
    if frames is None or isinstance(frames, (str, bytes)):
        raise InvalidInputError(f"frames must be a sequence of image arrays, got {type(frames).__name__}")
    if isinstance(frames, np.ndarray) and frames.ndim in (2, 3) and frames.dtype != object:
        if frames.ndim == 2 or (frames.ndim == 3 and frames.shape[2] in (1, 3, 4)):
            frames = [frames]
    try:
        frames = list(frames)
    except TypeError:
        raise InvalidInputError(
            f"frames must be a sequence of image arrays, got {type(frames).__name__}"
        ) from None
    if len(frames) < 1:
        raise InvalidInputError(
            "TS²P needs at least two images: a reference frame and one or more scan frames"
        )
    return frames


def channel_mean_gray(channels: Sequence[np.ndarray]) -> np.ndarray:
    """Gray as the plain mean of three uint8 channels, uint8 (H, W).

    Unlike luma, it weights every channel alike, so RGB and BGR frames give
    the same gray image, and hence the same flow and the same gap.
    """
    total = cv2.add(cv2.add(channels[0], channels[1], dtype=cv2.CV_16U), channels[2], dtype=cv2.CV_16U)
    return (total // 3).astype(np.uint8)


#: (c0 + c1 + c2 − 1) / 3, rounded, is ⌊(c0 + c1 + c2) / 3⌋ for integer sums
#: (the fraction is never ½): :func:`channel_mean_gray` in one OpenCV pass.
_MEAN_OF_CHANNELS = np.array([[1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0, -1.0 / 3.0]])


def _channel_mean_gray_uint8(colour: np.ndarray) -> np.ndarray:
    """:func:`channel_mean_gray` of a contiguous uint8 (H, W, 3) image, uint8 (H, W)."""
    return cv2.transform(colour, _MEAN_OF_CHANNELS)


def as_scan_image(image, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(gray, image): a checked frame as channel-symmetric gray and as uint8 colour (or gray).

    Parameters
    ----------
    image : array_like, shape (H, W), (H, W, 1), (H, W, 3) or (H, W, 4)
        Gray, RGB/BGR or RGBA; uint8, uint16, bool or float in [0, 1].
    name : str
        Name of the frame in messages.

    Returns
    -------
    gray : ndarray of uint8, shape (H, W)
        :func:`channel_mean_gray` of a colour frame.
    image : ndarray of uint8, shape (H, W, 3) or (H, W)
        The first three channels at 8 bits, or `gray` for a gray frame.

    Raises
    ------
    InvalidInputError
        As :func:`gapflyt._shared.validation.as_gray_uint8`.
    """
    arr = None if image is None else np.asarray(image)
    if arr is not None and arr.ndim == 3 and arr.shape[2] in (3, 4) and arr.dtype == np.uint8:
        # 8-bit colour needs no conversion: a check of its size, and the
        # channels' mean in one pass.
        check_image_size(arr.shape[1], arr.shape[0], name)
        colour = np.ascontiguousarray(arr[..., :3])
        return _channel_mean_gray_uint8(colour), colour
    if arr is not None and arr.ndim == 3 and arr.shape[2] in (3, 4) and arr.dtype != object:
        channels = [as_gray_uint8(arr[..., c], name) for c in range(3)]
        return channel_mean_gray(channels), np.dstack(channels)
    gray = as_gray_uint8(image if arr is None else arr, name)
    return gray, gray


def texture_level(gray: np.ndarray, short_side_px: int) -> float:
    """Standard deviation of the Laplacian, gray levels, at a short side of at most `short_side_px`.

    Measured on the frame reduced (never enlarged) to the analysis size, so
    that the same frames upsampled by any factor have the same texture.
    """
    shrink = short_side_px / min(gray.shape)
    if shrink < 1.0:
        size = (max(1, int(round(gray.shape[1] * shrink))), max(1, int(round(gray.shape[0] * shrink))))
        gray = cv2.resize(gray, size, interpolation=cv2.INTER_AREA)
    return float(cv2.Laplacian(gray, cv2.CV_32F).std())


def check_texture(gray: np.ndarray, min_texture: float, name: str, short_side_px: int) -> None:
    """Refuse a frame whose :func:`texture_level` is below `min_texture` gray levels.

    Raises
    ------
    NoTextureError
        Naming the frame: flow cannot measure parallax on a blank surface.
    """
    level = texture_level(gray, short_side_px)
    if level < min_texture:
        raise NoTextureError(
            f"{name} has almost no texture (Laplacian std {level:.2f} < {min_texture} at the analysis size); "
            "optical flow cannot measure parallax on a blank surface"
        )


#: Gray-level quantiles (percent) whose pairs fit a scan frame's exposure to
#: the reference's (:func:`match_exposure`); the tails are left out, where
#: clipping and the content entering the view dominate.
EXPOSURE_QUANTILES_PCT = tuple(range(5, 96, 5))

#: Short side, pixels, of the copies the exposure gain is fitted on.
EXPOSURE_FIT_SHORT_SIDE_PX = 96

#: Gray level below which a quantile is left out of the exposure fit.
MIN_EXPOSURE_LEVEL = 16.0

#: A gain is applied only when it departs from 1 by this many times the
#: median absolute deviation of the quantile ratios: measured on the shift
#: suite's tuning seeds, true exposure changes give 3.6–20, scans without one
#: (parallax, forward motion, the real Bebop frames) at most 1.6.
MIN_GAIN_CONSISTENCY = 3.0


def match_exposure(reference: np.ndarray, frame: np.ndarray) -> tuple[np.ndarray, float]:
    """`frame` with the exposure gain that brings its gray levels to the reference's.

    Brightness-constancy flows (DIS, Farnebäck, ...) read a change of
    exposure between two frames as motion, and the photometric checks read
    it as a mismatch. A camera's exposure (shutter time, analogue gain)
    scales the light it records: the change is a gain. The two frames of a
    scan see nearly the same surfaces, so the ratio of their gray-level
    quantiles, taken where they overlap under the dominant shift, is that
    gain; its median over the quantiles is robust to the parallax and to
    the few surfaces that differ.

    Parameters
    ----------
    reference, frame : ndarray of uint8, shape (H, W)

    Returns
    -------
    matched : ndarray of uint8, shape (H, W)
        `frame` itself when the gain moves no gray level of its range by a
        whole level or the quantiles do not agree on it
        (:data:`MIN_GAIN_CONSISTENCY`), else the frame times the gain
        (saturated to 0–255).
    gain : float
        ``matched ≈ gain · frame`` (1 when left as it is).
    """
    matched, gain, _ = match_exposure_and_shift(reference, frame)
    return matched, gain


def exposure_fit_copy(image: np.ndarray) -> np.ndarray:
    """`image` reduced (never enlarged) to a short side of :data:`EXPOSURE_FIT_SHORT_SIDE_PX`, the exposure fit's size."""
    shrink = min(1.0, EXPOSURE_FIT_SHORT_SIDE_PX / min(image.shape))
    if shrink >= 1.0:
        return image
    size = (max(1, round(image.shape[1] * shrink)), max(1, round(image.shape[0] * shrink)))
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA)


def match_exposure_and_shift(reference: np.ndarray, frame: np.ndarray, small_reference: np.ndarray | None = None,
                             ) -> tuple[np.ndarray, float, np.ndarray]:
    """:func:`match_exposure`, and the dominant shift (dx, dy) of `frame` from `reference` it was fitted under, pixels.

    `small_reference` is :func:`exposure_fit_copy` of `reference` when the
    caller fits several frames to it (computed here when omitted).
    """
    # The gain is a global property: a copy of about the analysis size is
    # enough to fit it, and keeps the fit's cost small at any input size.
    small_ref = exposure_fit_copy(reference) if small_reference is None else small_reference
    small_frame = exposure_fit_copy(frame)
    shrink = small_ref.shape[0] / reference.shape[0]
    ref_part, frame_part, small_shift = _overlap(small_ref, small_frame)
    shift = np.asarray(small_shift, dtype=np.float64) / shrink
    q_frame = _uint8_percentiles(frame_part, EXPOSURE_QUANTILES_PCT)
    q_ref = _uint8_percentiles(ref_part, EXPOSURE_QUANTILES_PCT)
    # Dark levels carry the sensor's noise and black level more than the exposure.
    lit = q_frame >= MIN_EXPOSURE_LEVEL
    if np.count_nonzero(lit) < len(q_frame) // 2:
        return frame, 1.0, shift  # a dark frame: too little light to fit a gain on
    ratios = q_ref[lit] / q_frame[lit]
    gain = float(np.median(ratios))
    spread = float(np.median(np.abs(ratios - gain)))
    # A change of exposure scales every level alike; different content (the
    # parallax of a forward motion, surfaces entering the view) scatters the
    # ratios instead, and is no reason to touch the frame.
    if abs(gain - 1.0) * q_frame[-1] < 1.0 or abs(gain - 1.0) < MIN_GAIN_CONSISTENCY * spread:
        return frame, 1.0, shift
    return cv2.convertScaleAbs(frame, alpha=gain, beta=0.0), gain, shift


def _uint8_percentiles(values: np.ndarray, percents) -> np.ndarray:
    """``np.percentile(values, percents)`` of a uint8 array, float64, from its histogram.

    The same numbers as NumPy's default (linear) method, bit for bit: the
    two order statistics around each virtual index ``(n − 1)·q`` are read off
    the cumulative histogram instead of a partition of the whole array (8×
    faster on the exposure fit's copies), and interpolated as NumPy does.
    """
    cumulative = np.cumsum(np.bincount(values.ravel(), minlength=256))
    n = int(cumulative[-1])
    if n == 0:
        return np.percentile(values, percents).astype(np.float64)  # NumPy's own answer to an empty array
    virtual = (n - 1) * (np.asarray(percents, dtype=np.float64) / 100.0)
    below = np.floor(virtual)
    t = virtual - below
    # The value of the i-th smallest element is the first level whose cumulative count exceeds i.
    lo = np.searchsorted(cumulative, np.clip(below, 0, n - 1).astype(np.intp), side="right").astype(np.float64)
    hi = np.searchsorted(cumulative, np.clip(below + 1, 0, n - 1).astype(np.intp), side="right").astype(np.float64)
    step = hi - lo
    # NumPy's lerp: from the upper end when t >= 0.5 (it is exact at t = 1).
    return np.where(t >= 0.5, hi - step * (1.0 - t), lo + step * t)


def _overlap(reference: np.ndarray, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """The parts of the two frames that see the same surfaces under their dominant shift, and the shift (dx, dy).

    The shift is the phase correlation's peak (the near wall's motion, which
    fills most of the view); what entered or left the view is cut off, so
    the two parts' gray levels differ by the exposure alone.
    """
    (dx, dy), _ = cv2.phaseCorrelate(reference.astype(np.float32), frame.astype(np.float32))
    h, w = reference.shape
    sx, sy = int(round(dx)), int(round(dy))
    if abs(sx) >= w // 2 or abs(sy) >= h // 2:
        return reference, frame, (dx, dy)
    ref_part = reference[max(0, -sy):h - max(0, sy), max(0, -sx):w - max(0, sx)]
    frame_part = frame[max(0, sy):h - max(0, -sy), max(0, sx):w - max(0, -sx)]
    return ref_part, frame_part, (dx, dy)


def flow_scale(shape: tuple[int, int], analysis_short_side_px: int, flow_at_analysis_size: bool) -> float:
    """Scale from the input size to the flow's size.

    Parameters
    ----------
    shape : (int, int)
        (H, W) of the input frames, pixels.
    analysis_short_side_px : int
        Short side of the analysis, pixels: smaller inputs are upsampled to it.
    flow_at_analysis_size : bool
        Reduce larger inputs to it too (else they keep their size).

    Returns
    -------
    scale : float
        > 1 upsampled, < 1 reduced, 1 unchanged.
    """
    short_side = min(shape)
    if flow_at_analysis_size and short_side > analysis_short_side_px:
        return analysis_short_side_px / short_side
    return max(1.0, analysis_short_side_px / short_side)


def prepare_scan(
    reference, frames: Sequence, *, min_texture: float, analysis_short_side_px: int, flow_at_analysis_size: bool
) -> ScanImages:
    """Check the scan's images and bring them to the flow's size (see :func:`flow_scale`).

    A scan frame without texture (black, blank) cannot be matched to the
    reference: it is left out, with a note; only the reference must have
    texture, and at least one scan frame.

    Parameters
    ----------
    reference : array_like, shape (H, W), (H, W, 1), (H, W, 3) or (H, W, 4)
        Reference frame, gray or colour (RGB or BGR alike).
    frames : sequence of array_like, same shapes
        The N ≥ 1 scan frames (one array counts as one frame).
    min_texture : float
        Smallest accepted :func:`texture_level`, gray levels.
    analysis_short_side_px : int
    flow_at_analysis_size : bool

    Returns
    -------
    ScanImages

    Raises
    ------
    InvalidInputError
        No scan frame, unreadable images, frames of different sizes, or a
        textureless reference or set of scan frames
        (:class:`~gapflyt.errors.NoTextureError`).
    """
    frames = frame_list(frames)
    ref_gray, ref_image = as_scan_image(reference, "reference frame")
    names = [f"scan frame {i + 1}" for i in range(len(frames))]
    grays = [as_scan_image(f, n)[0] for f, n in zip(frames, names)]
    check_same_shape([ref_gray, *grays], ["reference frame", *names])
    check_texture(ref_gray, min_texture, "reference frame", analysis_short_side_px)
    textured = [k for k, g in enumerate(grays) if texture_level(g, analysis_short_side_px) >= min_texture]
    if not textured:
        check_texture(grays[0], min_texture, "every scan frame" if len(grays) > 1 else names[0], analysis_short_side_px)
    notes = [f"{names[k]} left out: no texture to match to the reference" for k in range(len(grays)) if k not in textured]
    small_reference = exposure_fit_copy(ref_gray)
    matched = [match_exposure_and_shift(ref_gray, grays[k], small_reference) for k in textured]
    grays = [m[0] for m in matched]
    h, w = ref_gray.shape
    scale = flow_scale((h, w), analysis_short_side_px, flow_at_analysis_size)
    shifts = np.array([m[2] for m in matched], dtype=np.float64).reshape(-1, 2) * scale
    if scale != 1.0:
        size = (int(round(w * scale)), int(round(h * scale)))
        interpolation = cv2.INTER_LINEAR if scale > 1.0 else cv2.INTER_AREA
        ref_gray = resize_image(ref_gray, size, interpolation)
        grays = [resize_image(g, size, interpolation) for g in grays]
        ref_image = resize_image(ref_image, size, interpolation)
    return ScanImages(ref_gray, grays, ref_image, (h, w), scale, [k + 1 for k in textured], len(frames), notes,
                      shifts)


def resize_image(img: np.ndarray, size: tuple[int, int], interpolation: int) -> np.ndarray:
    """`img` at `size` (width, height) with OpenCV's `interpolation`; the same array when it already is."""
    if img.shape[1] == size[0] and img.shape[0] == size[1]:
        return img
    return cv2.resize(np.ascontiguousarray(img), size, interpolation=interpolation)


def resize_mask(mask: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A bool mask at `size` (width, height), by area/linear resampling and a 0.5 threshold."""
    if mask.shape[1] == size[0] and mask.shape[0] == size[1]:
        return mask
    shrinking = size[0] < mask.shape[1]
    resampled = cv2.resize(mask.astype(np.float32), size, interpolation=cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR)
    return resampled >= 0.5


#: Mean photometric weight below which a frame's flow has not matched it to
#: the reference (independent noise frames give 0.08–0.29; the benchmarks'
#: scans at least 0.55, the independent scenes at least 0.46): such a frame is
#: not a view of the same scene and is left out.
MIN_MATCHED_FLOW_QUALITY = 0.35


def select_frames(
    reference: np.ndarray,
    frames: Sequence[np.ndarray],
    flows: Sequence[np.ndarray],
    *,
    min_relative_quality: float,
    weighting: bool,
) -> tuple[list[int], list[np.ndarray] | None]:
    """The scan frames that go into the stack, and their per-pixel weights.

    A frame whose flow fails over much of the image (too large a
    displacement, motion blur) would only add noise to the stack: frames whose
    mean photometric weight (:func:`gapflyt.perception.parallax.photometric_weights`)
    is below `min_relative_quality` times the best frame's, or below
    :data:`MIN_MATCHED_FLOW_QUALITY` (not matched at all), are left out.

    Parameters
    ----------
    reference : ndarray of uint8, shape (h, w)
    frames : sequence of ndarray of uint8, shape (h, w)
    flows : sequence of ndarray of float32, shape (h, w, 2)
        Flow from `reference` to each of `frames`, pixels.
    min_relative_quality : float
        In [0, 1]; 0 keeps every frame.
    weighting : bool
        Return the photometric weights of the kept frames (else None).

    Returns
    -------
    used : list of int
        Indices of the kept frames, ascending.
    weights : list of ndarray of float32, shape (h, w), or None

    Raises
    ------
    InvalidInputError
        When no frame can be matched to the reference.
    """
    weights = [photometric_weights(reference, g, f) for g, f in zip(frames, flows)]
    quality = [float(wk.mean()) for wk in weights]
    matched = [k for k, q in enumerate(quality) if q >= MIN_MATCHED_FLOW_QUALITY]
    if not matched:
        raise InvalidInputError(
            f"no scan frame can be matched to the reference: the best flow maps {max(quality):.0%} of it onto "
            f"its frame (< {MIN_MATCHED_FLOW_QUALITY:.0%}); the frames must show the same scene from nearby poses"
        )
    best_quality = max(quality)
    used = [k for k in matched if quality[k] >= min_relative_quality * best_quality]
    return used, ([weights[k] for k in used] if weighting else None)
