"""The simulated odometry: the vehicle's true state as the ``nav_msgs/Odometry`` message an autopilot publishes.

A real autopilot hands the flight code its state estimate as a message: a
stamp in whole nanoseconds, the position, the attitude as a quaternion and
the velocity in the body frame (``child_frame_id`` ``base_link``). The
harness gives the mission exactly what such a message holds, decoded the
way :mod:`gapflyt.sources.bagread` decodes a recorded one, so that a flight
recorded as a bag (:mod:`gapflyt.sim.recording`) and replayed
(:mod:`gapflyt.sim.replay`) hands the mission the same numbers bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from gapflyt.sources.posetrack import rotations_from_quaternions
from gapflyt.vehicle.state import VehicleState

__all__ = ["NS_PER_S", "OdometryMessage"]

#: Nanoseconds per second: message stamps are whole nanoseconds.
NS_PER_S = 1_000_000_000


@dataclass(frozen=True, eq=False)
class OdometryMessage:
    """The fields of one odometry message.

    Attributes
    ----------
    stamp_ns : int
        Time from the start of the flight, nanoseconds.
    position : ndarray, shape (3,)
        World position, metres.
    quaternion_xyzw : ndarray, shape (4,)
        Body-to-world attitude, ROS order ``x, y, z, w``.
    body_velocity : ndarray, shape (3,)
        Velocity in the body frame, m/s (the message's twist, in ``base_link``).
    body_rates : ndarray, shape (3,)
        Angular velocity in the body frame, rad/s.
    """

    stamp_ns: int
    position: np.ndarray
    quaternion_xyzw: np.ndarray
    body_velocity: np.ndarray
    body_rates: np.ndarray

    @classmethod
    def from_state(cls, state: VehicleState) -> "OdometryMessage":
        """The message an autopilot would publish for the (true) `state`."""
        rotation = np.asarray(state.rotation, dtype=float)
        return cls(
            stamp_ns=int(round(float(state.time_s) * NS_PER_S)),
            position=np.array(state.position, dtype=float),
            quaternion_xyzw=Rotation.from_matrix(rotation).as_quat(),
            body_velocity=rotation.T @ np.asarray(state.velocity, dtype=float),
            body_rates=np.array(state.body_rates, dtype=float),
        )

    @property
    def time_s(self) -> float:
        return self.stamp_ns / NS_PER_S

    def estimate(self) -> VehicleState:
        """The state the flight code reads from the message.

        The same operations as the bag reader's (quaternion to matrix through
        :func:`~gapflyt.sources.posetrack.rotations_from_quaternions`, body
        to world velocity), so a replay of the recorded message gives the
        same array bit for bit.
        """
        rotation = rotations_from_quaternions(self.quaternion_xyzw[None], "odometry")
        velocity = np.einsum("nij,nj->ni", rotation, self.body_velocity[None])
        return VehicleState(self.time_s, self.position.copy(), velocity[0], rotation[0], self.body_rates.copy())
