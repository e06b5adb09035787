"""A first-order velocity response: the smallest vehicle model that flies a velocity command.

The dry-run mode of a link integrates its own commands with it (so a mission
sees a plausible state while nothing is sent), and the loopback peers use it
as their default dynamics until the rotorpy model is plugged in
(:mod:`gapflyt.hil.hooks`).
"""

from __future__ import annotations

import math

import numpy as np

from gapflyt._shared.validation import check_real
from gapflyt.links.messages import StateEstimate, VelocityCommand, yaw_rotation
from gapflyt.vehicle.state import VehicleState

__all__ = ["FirstOrderVelocity"]


class FirstOrderVelocity:
    """Velocity that follows the commanded one with a time constant; level attitude.

    Parameters
    ----------
    time_constant_s : float
        Time constant of the velocity response, seconds (> 0).
    position : array_like, shape (3,)
        Start position, odometry frame, metres.
    yaw_rad : float
        Start heading, rad.

    Notes
    -----
    The exact solution of ``dv/dt = (v_cmd - v) / tau`` over one step is used,
    so any step ``dt`` is stable. The commanded body velocity turns with the
    heading at the start of the step.
    """

    def __init__(self, time_constant_s: float = 0.2, position=(0.0, 0.0, 0.0), yaw_rad: float = 0.0):
        self.time_constant_s = check_real(time_constant_s, "time_constant_s", 0.0, low_open=True)
        self.time_s = 0.0
        self.position = np.asarray(position, dtype=float).reshape(3).copy()
        self.velocity = np.zeros(3)
        self.yaw_rad = check_real(yaw_rad, "yaw_rad")
        self.yaw_rate_radps = 0.0

    def step(self, command: VelocityCommand, dt: float) -> VehicleState:
        """Advance by `dt` seconds with `command` held; return the new state."""
        dt = check_real(dt, "dt", 0.0)
        target = yaw_rotation(self.yaw_rad) @ command.linear
        blend = 1.0 - math.exp(-dt / self.time_constant_s)
        new_velocity = self.velocity + (target - self.velocity) * blend
        self.position = self.position + 0.5 * (self.velocity + new_velocity) * dt
        self.velocity = new_velocity
        self.yaw_rate_radps = command.yaw_rate_radps
        self.yaw_rad = math.remainder(self.yaw_rad + command.yaw_rate_radps * dt, math.tau)
        self.time_s += dt
        return self.state

    @property
    def state(self) -> VehicleState:
        """Current state (world = odometry frame)."""
        return VehicleState(time_s=self.time_s, position=self.position.copy(), velocity=self.velocity.copy(),
                            rotation=yaw_rotation(self.yaw_rad), body_rates=np.array([0.0, 0.0, self.yaw_rate_radps]))

    def estimate(self, received_s: float) -> StateEstimate:
        """The current state as a :class:`StateEstimate` arriving at `received_s`."""
        s = self.state
        return StateEstimate(received_s=received_s, position=s.position, velocity=s.velocity,
                             rotation=s.rotation, body_rates=s.body_rates, vehicle_time_s=s.time_s)
