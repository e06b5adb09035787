"""Latency compensation of the visual servo: the gap's image error predicted to when the command acts.

In the simulator a frame is taken, servoed on and its command flown in the
same instant. On a vehicle the command acts later: the frame's age when the
mission gets it (encoding, the link, decoding, the estimate's own delay) plus
the command's trip over the link. Meanwhile the vehicle keeps moving, so
the servo corrects an error that is no longer there, overshoots, and
aligns late (at 2.5 m/s the HIL misses were 0.4-17 mm collisions after
~0.11 s of delay). :class:`LatencyCompensatedServo` wraps the mission's
controller and, like a Smith predictor reduced to kinematics, moves the
tracked safe point by what the vehicle's lateral and vertical velocity
does to it until the command acts::

    e(t_act) = e(t_capture) - (v_right, -v_up) * (t_act - t_capture)

(``e`` the (right, down) error on the wall, metres), then hands the
prediction to the wrapped controller. Without a target it passes through.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from gapflyt.control.controller_template import GapServoControllerTemplate, Observation, level_axes
from gapflyt.errors import InvalidInputError

__all__ = ["LatencyCompensatedServo"]


class LatencyCompensatedServo(GapServoControllerTemplate):
    """The wrapped servo on the error predicted to the command's action (see the module notes).

    Parameters
    ----------
    inner : GapServoControllerTemplate
        The mission's controller.
    delay_s : callable
        ``delay_s(capture_time_s) -> seconds`` from a frame's capture (mission time) to when a command sent now acts.
    velocity : callable, optional
        ``velocity() -> ndarray (3,)``, the latest velocity estimate (mission frame, m/s); default: the
        observation's own (at the capture).
    """

    def __init__(self, inner: GapServoControllerTemplate, delay_s: Callable[[float], float],
                 velocity: Callable[[], np.ndarray | None] | None = None):
        if not isinstance(inner, GapServoControllerTemplate):
            raise InvalidInputError(f"inner must be a GapServoControllerTemplate, got {type(inner).__name__}")
        self.inner, self.delay_s, self.velocity = inner, delay_s, velocity
        self.control_abstraction = inner.control_abstraction
        #: The last prediction's shift of the error, (right, down) metres.
        self.last_shift_m = np.zeros(2)

    def reset(self) -> None:
        self.inner.reset()

    def update(self, t: float, observation: Observation, forward_speed_mps: float) -> dict:
        target = observation.target
        if target is None:
            return self.inner.update(t, observation, forward_speed_mps)
        delay = max(0.0, float(self.delay_s(observation.time_s)))
        latest = None if self.velocity is None else self.velocity()
        v = np.asarray(observation.odometry.velocity if latest is None else latest, dtype=float)
        _, right, up = level_axes(observation.odometry)
        self.last_shift_m = np.array([v @ right, -(v @ up)]) * delay
        shift_px = self.last_shift_m * (target.focal_px / target.depth_m)
        predicted = dataclasses.replace(target, safe_point_px=tuple(np.subtract(target.safe_point_px, shift_px)))
        return self.inner.update(t, dataclasses.replace(observation, target=predicted), forward_speed_mps)
