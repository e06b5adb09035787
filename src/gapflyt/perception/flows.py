"""TS²P's flow stage: dense flow from the reference to each scan frame, and its analysis-size copy.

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

from gapflyt.errors import NoMotionError
from gapflyt.flow.backends import DEFAULT_FLOW_METHOD, compute_flow
from gapflyt.perception.frames import resize_image

__all__ = ["scan_flows", "AnalysisScan", "at_analysis_size", "check_motion"]


@lru_cache(maxsize=4)
def _flow_pool(workers: int) -> ThreadPoolExecutor:
    # Kept for the life of the process: its threads keep their flow backends
    # (and the backends their buffers) from one detection to the next, which
    # a pool made per call would rebuild every time.
    return ThreadPoolExecutor(max_workers=workers, thread_name_prefix="gapflyt-flow")


def scan_flows(
    reference: np.ndarray,
    frames: Sequence[np.ndarray],
    flow=DEFAULT_FLOW_METHOD,
    max_workers: int = 2,
) -> list[np.ndarray]:
    """Dense flow from `reference` to each of `frames`.

    Parameters
    ----------
    reference : ndarray of uint8, shape (H, W)
    frames : sequence of ndarray of uint8, shape (H, W)
    flow : str or object
        Backend name or object, as ``method`` of :func:`gapflyt.flow.compute_flow`.
    max_workers : int
        Threads for the flows (OpenCV releases the GIL).

    Returns
    -------
    flows : list of ndarray of float32, shape (H, W, 2)
        Pixels, one per frame.
    """
    if max_workers > 1 and len(frames) > 1:
        pool = _flow_pool(min(max_workers, len(frames)))
        return list(pool.map(lambda f: compute_flow(reference, f, method=flow), frames))
    return [compute_flow(reference, f, method=flow) for f in frames]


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
