"""What a link has received, for the flight code's threads: the last seconds of estimates and the latest frame.

:class:`Reception` keeps every state estimate of the last few seconds (a
camera frame is paired with the estimate of its capture, which is rarely
the latest one) and the latest decoded frame, with a condition to wait on
for the next one. A frame stamped on the vehicle's clock keeps its stamp
(:meth:`Reception.stamp`), which goes onto the local clock through the
estimates' own stamps (:meth:`Reception.local_time`).
"""

from __future__ import annotations

import bisect
import math
import threading
import time
from collections import deque

import numpy as np

from gapflyt.links.messages import StateEstimate
from gapflyt.vehicle.camera_mount import CameraFrame

__all__ = ["ESTIMATE_BUFFER_LENGTH", "Reception"]

#: Estimates kept (a few seconds of a 30-250 Hz stream).
ESTIMATE_BUFFER_LENGTH = 1024
#: Frames whose capture stamps are kept for :meth:`Reception.stamp`.
STAMPS_KEPT = 64


class Reception:
    """Buffered estimates and the latest camera frame of one link (thread-safe)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._estimates: deque[StateEstimate] = deque(maxlen=ESTIMATE_BUFFER_LENGTH)
        self._frame: CameraFrame | None = None
        self._frame_ready = threading.Condition()
        self._frame_count = 0
        self._stamps: dict[int, float] = {}

    def add_estimate(self, estimate: StateEstimate) -> None:
        with self._lock:
            self._estimates.append(estimate)

    def estimates_since(self, time_s: float) -> list[StateEstimate]:
        """Every buffered estimate received after `time_s` (monotonic clock), oldest first."""
        with self._lock:
            return [e for e in self._estimates if e.received_s > time_s]

    def newest_stamp_s(self) -> float:
        """The vehicle's stamp of the newest stamped estimate, seconds (-inf: none)."""
        with self._lock:
            for e in reversed(self._estimates):
                if math.isfinite(e.vehicle_time_s):
                    return e.vehicle_time_s
        return -math.inf

    def local_time(self, vehicle_time_s: float) -> float:
        """A time on the vehicle's clock (the estimates' stamps) on the local monotonic clock, seconds.

        It is the arrival time of the estimate stamped `vehicle_time_s`,
        interpolated between the estimates stamped around it (beyond them:
        the nearest one's arrival-minus-stamp offset added). A frame's
        capture stamp so maps onto the arrival of the estimate of its
        capture, and pairing them by arrival time is exact whatever the
        link's latency and either clock's hiccups. Without stamped estimates: now.
        """
        with self._lock:
            stamped = [(e.vehicle_time_s, e.received_s) for e in self._estimates if math.isfinite(e.vehicle_time_s)]
        if not stamped:
            return time.monotonic()
        stamps = [t for t, _ in stamped]
        i = bisect.bisect_left(stamps, vehicle_time_s)
        if i == 0 or i == len(stamped):
            t, received = stamped[0 if i == 0 else -1]
            return received + (vehicle_time_s - t)
        (t0, r0), (t1, r1) = stamped[i - 1], stamped[i]
        return r0 if t1 <= t0 else r0 + (vehicle_time_s - t0) / (t1 - t0) * (r1 - r0)

    def add_frame(self, image: np.ndarray, time_s: float, stamp_s: float | None = None) -> None:
        """A new latest frame at `time_s` (local clock), with its capture stamp on the vehicle's clock if it has one."""
        with self._frame_ready:
            self._frame = CameraFrame(index=self._frame_count, time_s=time_s, image=image)
            if stamp_s is not None:
                self._stamps[self._frame_count] = float(stamp_s)
                self._stamps.pop(self._frame_count - STAMPS_KEPT, None)
            self._frame_count += 1
            self._frame_ready.notify_all()

    def stamp(self, index: int) -> float | None:
        """The capture stamp (vehicle's clock, seconds) of frame `index`, or None."""
        return self._stamps.get(index)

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
