"""What a link has received, for the flight code's threads: the last seconds of estimates and the latest frame.

:class:`Reception` keeps every state estimate of the last few seconds (a
camera frame is paired with the estimate of its capture, which is rarely
the latest one) and the latest decoded frame, with a condition to wait on
for the next one. A frame stamped on the vehicle's clock goes onto the
local clock through the estimates' own stamps (:meth:`Reception.local_time`).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque

import numpy as np

from gapflyt.links.messages import StateEstimate
from gapflyt.vehicle.camera_mount import CameraFrame

__all__ = ["CLOCK_OFFSET_ESTIMATES", "ESTIMATE_BUFFER_LENGTH", "Reception"]

#: Estimates kept (a few seconds of a 30-250 Hz stream).
ESTIMATE_BUFFER_LENGTH = 1024
#: Estimates whose arrival-minus-stamp offsets map a frame's capture stamp onto the local clock.
CLOCK_OFFSET_ESTIMATES = 30


class Reception:
    """Buffered estimates and the latest camera frame of one link (thread-safe)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._estimates: deque[StateEstimate] = deque(maxlen=ESTIMATE_BUFFER_LENGTH)
        self._frame: CameraFrame | None = None
        self._frame_ready = threading.Condition()
        self._frame_count = 0

    def add_estimate(self, estimate: StateEstimate) -> None:
        with self._lock:
            self._estimates.append(estimate)

    def estimates_since(self, time_s: float) -> list[StateEstimate]:
        """Every buffered estimate received after `time_s` (monotonic clock), oldest first."""
        with self._lock:
            return [e for e in self._estimates if e.received_s > time_s]

    def local_time(self, vehicle_time_s: float) -> float:
        """A time on the vehicle's clock (the estimates' stamps) on the local monotonic clock, seconds.

        It adds the median offset between arrival and stamp of the last
        estimates, so a frame's capture maps to the arrival of the estimate
        of its capture: pairing them cancels the link's latency. Without
        stamped estimates: now.
        """
        with self._lock:
            recent = list(self._estimates)[-CLOCK_OFFSET_ESTIMATES:]
        offsets = [e.received_s - e.vehicle_time_s for e in recent if math.isfinite(e.vehicle_time_s)]
        return vehicle_time_s + float(np.median(offsets)) if offsets else time.monotonic()

    def add_frame(self, image: np.ndarray, time_s: float) -> None:
        with self._frame_ready:
            self._frame = CameraFrame(index=self._frame_count, time_s=time_s, image=image)
            self._frame_count += 1
            self._frame_ready.notify_all()

    @property
    def frame(self) -> CameraFrame | None:
        return self._frame

    def wait_frame(self, after_index: int, timeout_s: float) -> CameraFrame | None:
        """The latest frame once one newer than `after_index` is there; None after `timeout_s` seconds without."""
        with self._frame_ready:
            self._frame_ready.wait_for(lambda: self._frame is not None and self._frame.index > after_index,
                                       timeout=timeout_s)
            frame = self._frame
        return frame if frame is not None and frame.index > after_index else None
