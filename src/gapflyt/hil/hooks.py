"""The two hooks through which a loopback peer simulates its vehicle: dynamics and camera.

A peer calls ``dynamics_step(command, dt) -> VehicleState`` on every physics
step with the body-frame velocity command it is flying (the one the link
delivered, or its own take-off, hold and landing commands), and
``render(state) -> image`` for every video frame it streams. The defaults
here are a first-order velocity response and a test pattern; the HIL
harness plugs in the rotorpy model (:class:`gapflyt.sim.dynamics.Quadrotor`,
turning the body command into its world ``cmd_v``) and the scene renderer
(:class:`gapflyt.sim.sensors.OnboardCamera`).

Peers run in their own process, so the hooks travel as picklable factories
(module-level functions, classes or :func:`functools.partial` of them) that
the peer calls once. The peer calls the dynamics once with ``dt = 0`` to
read the initial state. A rotorpy hook, for example::

    def rotorpy_dynamics(start=(0.0, 0.0, 0.0)):
        quadrotor = Quadrotor()
        state = quadrotor.reset(start)

        def step(command, dt):
            nonlocal state
            heading = math.atan2(state.rotation[1, 0], state.rotation[0, 0])
            world = yaw_rotation(heading) @ command.linear
            for _ in range(round(dt / quadrotor.dt)):
                state = quadrotor.step({"cmd_v": world})
            return state

        return step
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from gapflyt._shared.validation import check_integer
from gapflyt.links.kinematics import FirstOrderVelocity
from gapflyt.links.messages import VelocityCommand
from gapflyt.vehicle.state import VehicleState

__all__ = ["DynamicsStep", "Renderer", "TestPattern", "first_order_dynamics"]


class DynamicsStep(Protocol):
    """``dynamics_step(command, dt) -> state``: advance the vehicle by `dt` seconds flying `command`."""

    def __call__(self, command: VelocityCommand, dt: float) -> VehicleState: ...


class Renderer(Protocol):
    """``render(state) -> image``: the onboard camera's RGB uint8 (H, W, 3) image of the vehicle in `state`."""

    def __call__(self, state: VehicleState) -> np.ndarray: ...


def first_order_dynamics(time_constant_s: float = 0.2, position=(0.0, 0.0, 0.0)) -> DynamicsStep:
    """The default dynamics: :class:`~gapflyt.links.kinematics.FirstOrderVelocity` from `position` (odometry frame, m)."""
    return FirstOrderVelocity(time_constant_s, position).step


class TestPattern:
    """A renderer that draws bars shifted by the vehicle's position (enough to see frames arrive and move).

    Parameters
    ----------
    width, height : int
        Image size, pixels (even, >= 16, as H.264 wants).
    """

    __test__ = False  # not a pytest class

    def __init__(self, width: int = 160, height: int = 120):
        for name, value in (("width", width), ("height", height)):
            check_integer(value, name, 16)
        self.width, self.height = int(width) // 2 * 2, int(height) // 2 * 2

    def __call__(self, state: VehicleState) -> np.ndarray:
        columns = np.arange(self.width) + int(round(100.0 * state.position[1]))
        row = ((columns // 16) % 2 * 200 + 30).astype(np.uint8)
        image = np.repeat(row[None, :], self.height, axis=0)
        return np.stack([image, image[:, ::-1], np.full_like(image, 90)], axis=2)
