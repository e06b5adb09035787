"""What the onboard mission records: its accepted detections and, for the video, its frames."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gapflyt.mission.status import MissionPhase
from gapflyt.perception.gapsize import GapSize

__all__ = ["AcceptedDetection", "FrameRecord"]


@dataclass(frozen=True, eq=False)
class AcceptedDetection:
    """A scan's detection that passed the confidence test (GapFlyt Sec. III-A).

    A harness scores it against the ground truth of its reference frame.

    Attributes
    ----------
    frame_index : int
        Index of the reference frame (:class:`~gapflyt.vehicle.camera_mount.CameraFrame`).
    opening : ndarray of bool, shape (H, W)
        The detected opening in the reference frame.
    gap_size : GapSize or None
        Its metric size; None when the scan gave no wall depth.
    xi : ndarray of float32, shape (h, w), or None
        The detection's Ξ (for logs such as ``--rerun``; the mission does not use it).
    """

    frame_index: int
    opening: np.ndarray
    gap_size: GapSize | None
    xi: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class FrameRecord:
    """One onboard frame with what the mission made of it (for the video).

    Attributes
    ----------
    time_s : float
        Capture time, seconds.
    image : ndarray of uint8, shape (H, W, 3)
    phase : MissionPhase
        Phase after the frame was processed.
    safe_point_px, body_point_px : (float, float) or None
        Safe point and the body centre's projection, raw-frame pixels (None
        when the gap was not tracked).
    contour_px : ndarray, shape (K, 2), or None
        Outline of the tracked opening, raw-frame pixels.
    """

    time_s: float
    image: np.ndarray
    phase: MissionPhase
    safe_point_px: tuple[float, float] | None
    body_point_px: tuple[float, float] | None
    contour_px: np.ndarray | None
