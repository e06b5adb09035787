"""TS²P's flow stage: dense flow from the reference to each scan frame, and its analysis-size copy.

A frame far from the reference is reached through the scan frames between
them, one step at a time, and the flows are composed (:func:`scan_flows`
with ``chain``): over a long baseline a flow method's coarse-to-fine search
follows the dominant wall and gives the far side seen through a gap the
wall's flow.

References
----------
.. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
   "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
   For Quadrotor Flight", IEEE RA-L 2018, Sec. II "Gap Detection using
   TS²P" (the flows from the reference frame to the N scan frames).
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from gapflyt._shared.imaging import pixel_grid
from gapflyt.errors import NoMotionError
from gapflyt.flow.backends import DEFAULT_FLOW_METHOD, compute_flow
from gapflyt.perception.frames import resize_image

__all__ = ["scan_flows", "chain_order", "compose_flows", "dominant_shifts", "AnalysisScan", "at_analysis_size",
           "check_motion", "CHAIN_MIN_SHIFT_FRACTION", "SHIFT_FIT_SHORT_SIDE_PX"]

#: A frame is matched through a nearer scan frame (a chain) only when its
#: dominant shift from the reference exceeds this share of the image
#: diagonal; below it the direct flow is as good and composing would only
#: add the interpolation of a second field.
CHAIN_MIN_SHIFT_FRACTION = 0.03

#: Short side, pixels, of the copies the dominant shifts are measured on.
SHIFT_FIT_SHORT_SIDE_PX = 96


@lru_cache(maxsize=4)
def _flow_pool(workers: int) -> ThreadPoolExecutor:
    # Kept for the life of the process: its threads keep their flow backends
    # (and the backends their buffers) from one detection to the next, which
    # a pool made per call would rebuild every time.
    return ThreadPoolExecutor(max_workers=workers, thread_name_prefix="gapflyt-flow")


def dominant_shifts(reference: np.ndarray, frames: Sequence[np.ndarray]) -> np.ndarray:
    """Each frame's dominant shift from `reference` (phase correlation on small copies), pixels, shape (N, 2)."""
    shrink = min(1.0, SHIFT_FIT_SHORT_SIDE_PX / min(reference.shape))
    size = (max(1, round(reference.shape[1] * shrink)), max(1, round(reference.shape[0] * shrink)))
    small_ref = resize_image(reference, size, cv2.INTER_AREA).astype(np.float32)
    window = cv2.createHanningWindow(size, cv2.CV_32F)
    shifts = [cv2.phaseCorrelate(small_ref, resize_image(f, size, cv2.INTER_AREA).astype(np.float32), window)[0]
              for f in frames]
    return np.array(shifts, dtype=np.float64).reshape(-1, 2) / shrink


def chain_order(shifts: np.ndarray, min_shift_px: float) -> list[int]:
    """For each frame, the index of the frame its flow is chained through, or -1 for the reference.

    The frames are split by the side of the reference they lie on (the sign
    of their shift along the largest one) and sorted by distance; a frame
    shifted by more than `min_shift_px` is matched to the previous frame on
    its side when that one is nearer to it than the reference is. The order
    in which the frames were given does not matter.
    """
    n = len(shifts)
    predecessor = [-1] * n
    if n < 2:
        return predecessor
    axis = shifts[int(np.argmax(np.linalg.norm(shifts, axis=1)))]
    along = shifts @ axis / (np.linalg.norm(axis) or 1.0)
    for side in (along > 0, along <= 0):
        members = sorted(np.flatnonzero(side), key=lambda k: (abs(along[k]), k))
        for prev, k in zip(members, members[1:]):
            far = np.linalg.norm(shifts[k]) > min_shift_px
            if far and np.linalg.norm(shifts[k] - shifts[prev]) < np.linalg.norm(shifts[k]):
                predecessor[k] = int(prev)
    return predecessor


def compose_flows(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """The flow of `first` followed by `second` (defined on `first`'s target), float32 (H, W, 2).

    ``first(x) + second(x + first(x))``, bilinear, the border replicated.
    """
    xs, ys = pixel_grid(*first.shape[:2])
    moved = cv2.remap(second, xs + first[..., 0], ys + first[..., 1], cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REPLICATE)
    return first + moved


def scan_flows(
    reference: np.ndarray,
    frames: Sequence[np.ndarray],
    flow=DEFAULT_FLOW_METHOD,
    max_workers: int = 2,
    chain: bool = False,
    shifts_px: np.ndarray | None = None,
) -> list[np.ndarray]:
    """Dense flow from `reference` to each of `frames`.

    With `chain`, a frame far from the reference (:data:`CHAIN_MIN_SHIFT_FRACTION`)
    is matched to the nearest scan frame between them and the two flows are
    composed (:func:`chain_order`, :func:`compose_flows`): each flow then
    spans one step of the scan. A flow method's coarse-to-fine search follows
    the dominant near wall; over a long baseline the far side seen through a
    gap moves tens of pixels less than the wall, past what the finest levels
    correct, and takes the wall's flow. One step at a time it does not.

    Parameters
    ----------
    reference : ndarray of uint8, shape (H, W)
    frames : sequence of ndarray of uint8, shape (H, W)
    flow : str or object
        Backend name or object, as ``method`` of :func:`gapflyt.flow.compute_flow`
        (an object, such as given flows, is never chained).
    max_workers : int
        Threads for the flows (OpenCV releases the GIL).
    chain : bool
        Chain the flows of far frames through nearer ones.
    shifts_px : ndarray of float, shape (N, 2), optional
        Each frame's dominant shift from `reference`, pixels, when already
        measured (:attr:`gapflyt.perception.frames.ScanImages.shifts_px`);
        else :func:`dominant_shifts`.

    Returns
    -------
    flows : list of ndarray of float32, shape (H, W, 2)
        Pixels, one per frame.
    """
    predecessor = [-1] * len(frames)
    if chain and isinstance(flow, str) and len(frames) > 1:
        min_shift = CHAIN_MIN_SHIFT_FRACTION * float(np.hypot(*reference.shape))
        shifts = dominant_shifts(reference, frames) if shifts_px is None else np.asarray(shifts_px, float)
        predecessor = chain_order(shifts, min_shift)
    sources = [reference if p < 0 else frames[p] for p in predecessor]
    if max_workers > 1 and len(frames) > 1:
        pool = _flow_pool(min(max_workers, len(frames)))
        steps = list(pool.map(lambda pair: compute_flow(pair[0], pair[1], method=flow), zip(sources, frames)))
    else:
        steps = [compute_flow(a, b, method=flow) for a, b in zip(sources, frames)]
    flows: list[np.ndarray | None] = [None] * len(frames)

    def resolved(k: int) -> np.ndarray:
        if flows[k] is None:
            p = predecessor[k]
            flows[k] = steps[k] if p < 0 else compose_flows(resolved(p), steps[k])
        return flows[k]

    return [resolved(k) for k in range(len(frames))]


@dataclass(frozen=True)
class AnalysisScan:
    """Reference, scan frames and their flows at the analysis size.

    Attributes
    ----------
    reference : ndarray of uint8, shape (ah, aw)
    frames : list of ndarray of uint8, shape (ah, aw)
    flows : list of ndarray of float32, shape (ah, aw, 2)
        Displacements in analysis pixels.
    shrink : float
        Analysis size over flow size (<= 1).
    """

    reference: np.ndarray
    frames: list[np.ndarray]
    flows: list[np.ndarray]
    shrink: float

    @property
    def shape(self) -> tuple[int, int]:
        """(ah, aw), pixels."""
        return self.reference.shape

    @property
    def diagonal_px(self) -> float:
        """Diagonal of the analysis image, pixels: the unit of every size fraction."""
        ah, aw = self.shape
        return float(np.hypot(ah, aw))


def at_analysis_size(
    reference: np.ndarray, frames: Sequence[np.ndarray], flows: Sequence[np.ndarray], short_side_px: int
) -> AnalysisScan:
    """The scan reduced (never enlarged) to a short side of `short_side_px`.

    Ξ and the candidate search run at this size: the flow holds no finer depth
    detail (DIS's finest level is half the input), and every pixel size there
    is a share of the diagonal.
    """
    fh, fw = reference.shape
    shrink = min(1.0, short_side_px / min(fh, fw))
    if shrink >= 1.0:
        return AnalysisScan(reference, list(frames), list(flows), shrink)
    size = (int(round(fw * shrink)), int(round(fh * shrink)))
    return AnalysisScan(
        resize_image(reference, size, cv2.INTER_AREA),
        [resize_image(g, size, cv2.INTER_AREA) for g in frames],
        [resize_image(f, size, cv2.INTER_AREA) * np.float32(shrink) for f in flows],
        shrink,
    )


def check_motion(median_magnitudes: Sequence[float], to_input_px: float, min_motion_px: float) -> None:
    """Refuse a scan in which no frame moved by `min_motion_px` (median flow, input pixels).

    Parameters
    ----------
    median_magnitudes : sequence of float
        Median flow magnitude of each frame, in the flow's pixels.
    to_input_px : float
        Input pixels per flow pixel.
    min_motion_px : float

    Raises
    ------
    NoMotionError
        The camera must translate during the scan.
    """
    motion = max(median_magnitudes) * to_input_px
    if motion < min_motion_px:
        raise NoMotionError(
            f"no motion between the reference and the scan frames (median flow "
            f"{motion:.3f} px < {min_motion_px} px): the camera must translate "
            "during the scan"
        )
