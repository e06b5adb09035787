"""The mission's frame on a real vehicle, and the history of estimates that camera frames are paired with.

The onboard mission was written in the simulator's world frame: z up, the
vehicle facing +y at the start, the active scan along the world's x-z
diagonal (to the vehicle's right and up). A vehicle's odometry frame has its
own origin and heading (a Tello's: the take-off point and its power-on
heading; PX4's: north, west, up). :class:`MissionFrame` fixes the mission
frame M at the start of the mission: origin at the vehicle's position then,
the heading then along +y. Estimates go from odometry into M, commands from
M back into odometry.

Time in M starts at zero at the mission's start (the mission measures its
phases from there).
"""

from __future__ import annotations

import bisect
import math
import threading
from collections import deque

import numpy as np
from scipy.spatial.transform import Rotation

from gapflyt._shared.validation import check_real
from gapflyt.errors import InvalidInputError
from gapflyt.links.messages import StateEstimate, yaw_rotation
from gapflyt.vehicle.state import VehicleState

__all__ = ["EstimateHistory", "MissionFrame"]

#: Heading of the vehicle in the mission frame at the start: facing +y, rad.
MISSION_START_HEADING_RAD = math.pi / 2


class MissionFrame:
    """The mission frame M, fixed by the estimate at the mission's start (see the module notes).

    Parameters
    ----------
    start : StateEstimate
        The estimate at the mission's start: its position is M's origin, its
        heading M's +y, its arrival M's time zero.
    """

    def __init__(self, start: StateEstimate):
        if not isinstance(start, StateEstimate):
            raise InvalidInputError(f"start must be a StateEstimate, got {type(start).__name__}")
        self.origin_m = np.asarray(start.position, dtype=float).copy()
        self.start_s = float(start.received_s)
        # R_mission_odometry turns the start heading onto +y.
        self.rotation = yaw_rotation(MISSION_START_HEADING_RAD - start.yaw_rad)

    def time(self, monotonic_s: float) -> float:
        """Mission time of a monotonic-clock time, seconds."""
        return float(monotonic_s) - self.start_s

    def state(self, estimate: StateEstimate) -> VehicleState:
        """The estimate as a :class:`VehicleState` in M, timed in mission time."""
        r = self.rotation
        return VehicleState(time_s=self.time(estimate.received_s), position=r @ (estimate.position - self.origin_m),
                            velocity=r @ estimate.velocity, rotation=r @ estimate.rotation,
                            body_rates=np.asarray(estimate.body_rates, dtype=float).copy())

    def to_odometry(self, velocity_m) -> np.ndarray:
        """A velocity (3,) from M into the odometry frame, m/s."""
        return self.rotation.T @ np.asarray(velocity_m, dtype=float).reshape(3)


class EstimateHistory:
    """The last few seconds of estimates (mission frame), to look up the state at a frame's exposure.

    Parameters
    ----------
    span_s : float
        How far back the history reaches, seconds (> 0).
    """

    def __init__(self, span_s: float = 2.0):
        self.span_s = check_real(span_s, "span_s", 0.0, low_open=True)
        self._states: deque[VehicleState] = deque()
        self._lock = threading.Lock()  # the control thread adds, the perception thread looks up

    def add(self, state: VehicleState) -> None:
        """Append `state` (newer than the last one; older ones are ignored)."""
        with self._lock:
            if self._states and state.time_s <= self._states[-1].time_s:
                return
            self._states.append(state)
            while self._states and self._states[0].time_s < state.time_s - self.span_s:
                self._states.popleft()

    @property
    def newest_time_s(self) -> float:
        """Time of the newest state, seconds (-inf when empty)."""
        with self._lock:
            return self._states[-1].time_s if self._states else -math.inf

    def __len__(self) -> int:
        return len(self._states)

    def at(self, time_s: float) -> VehicleState | None:
        """The state at `time_s`: position, velocity and body rates interpolated linearly, attitude spherically.

        Before the first state the first is returned, after the last the last
        (never extrapolated); None when the history is empty.
        """
        with self._lock:
            states = list(self._states)
        if not states:
            return None
        times = [s.time_s for s in states]
        i = bisect.bisect_left(times, time_s)
        if i == 0:
            return states[0]
        if i == len(times):
            return states[-1]
        a, b = states[i - 1], states[i]
        w = (time_s - a.time_s) / (b.time_s - a.time_s)
        return VehicleState(time_s=float(time_s), position=a.position + w * (b.position - a.position),
                            velocity=a.velocity + w * (b.velocity - a.velocity),
                            rotation=_slerp(a.rotation, b.rotation, w),
                            body_rates=a.body_rates + w * (b.body_rates - a.body_rates))


def _slerp(r0: np.ndarray, r1: np.ndarray, w: float) -> np.ndarray:
    """The rotation `w` of the way from `r0` to `r1` (3, 3) along the shortest arc (the attitude between two samples)."""
    delta = Rotation.from_matrix(r0.T @ r1).as_rotvec()
    return r0 @ Rotation.from_rotvec(w * delta).as_matrix()
