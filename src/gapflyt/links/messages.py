"""What travels over a vehicle link, in gapflyt's frames: velocity commands, state estimates, link states.

Frames
------
Body frame B: x forward, y left, z up (rotorpy's, as in
:mod:`gapflyt.vehicle.body`). Odometry frame O: the frame in which the
vehicle reports its estimate, z up, right-handed; its origin and heading are
the vehicle's (a Tello: the take-off point, x along the take-off heading; a
MAVLink autopilot: its local NED origin, turned into x north, y west, z up).
Adapters convert from the vehicle's own conventions (a Tello's clockwise
yaw, MAVLink's NED and FRD) so that nothing above them sees those.

Clocks
------
Every time here is on the client's ``time.monotonic()`` clock, seconds (on
Linux one clock for all processes of the machine, so a loopback peer's
records compare with the client's directly); the vehicle's own clock, where
it reports one, is kept apart as ``vehicle_time_s``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from gapflyt._shared.validation import check_real
from gapflyt.vehicle.state import VehicleState

__all__ = ["HOVER", "Z_DOWN_TO_Z_UP", "LinkState", "StateEstimate", "VelocityCommand", "aircraft_rotation", "yaw_rotation"]


class LinkState(enum.Enum):
    """State of the link as the client sees it."""

    #: Not connected yet (or the handshake is running).
    CONNECTING = "connecting"
    #: Datagrams and state estimates arrive.
    OK = "ok"
    #: Datagrams arrive but no state estimate for longer than the stale-state limit.
    STALE_STATE = "stale_state"
    #: Nothing has arrived for longer than the link-lost limit.
    LOST = "lost"
    #: Closed by the client.
    CLOSED = "closed"


#: Flip between z-down frames (NED world, FRD body: a Tello's, MAVLink's) and gapflyt's z-up ones: y and z change sign.
Z_DOWN_TO_Z_UP = np.diag([1.0, -1.0, -1.0])


def aircraft_rotation(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """Body-to-world rotation in gapflyt's z-up frames from aircraft Euler angles, shape (3, 3).

    The angles are the Z-Y-X sequence (yaw, pitch, roll) of a body frame x
    forward, y right, z down in a z-down world (NED); yaw is clockwise seen
    from above. Both frames are flipped by :data:`Z_DOWN_TO_Z_UP`.
    """
    from scipy.spatial.transform import Rotation

    r_down = Rotation.from_euler("ZYX", [yaw_rad, pitch_rad, roll_rad]).as_matrix()
    return Z_DOWN_TO_Z_UP @ r_down @ Z_DOWN_TO_Z_UP


def yaw_rotation(yaw_rad: float) -> np.ndarray:
    """Rotation about z by `yaw_rad` (counter-clockwise seen from above), shape (3, 3)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class VelocityCommand:
    """A velocity set-point in the body frame, heading-aligned (x forward, y left, z up).

    Both links interpret it in the frame that turns with the vehicle's yaw
    only (a Tello's sticks; MAVLink ``MAV_FRAME_BODY_OFFSET_NED``), so a
    tilted vehicle still climbs with ``vz``.

    Parameters
    ----------
    vx_mps, vy_mps, vz_mps : float
        Forward, leftward and upward speed, m/s.
    yaw_rate_radps : float
        Yaw rate, rad/s, counter-clockwise seen from above.
    """

    vx_mps: float = 0.0
    vy_mps: float = 0.0
    vz_mps: float = 0.0
    yaw_rate_radps: float = 0.0

    def __post_init__(self):
        for name in ("vx_mps", "vy_mps", "vz_mps", "yaw_rate_radps"):
            object.__setattr__(self, name, check_real(getattr(self, name), name))

    @property
    def linear(self) -> np.ndarray:
        """(vx, vy, vz), m/s, shape (3,)."""
        return np.array([self.vx_mps, self.vy_mps, self.vz_mps])

    @property
    def speed_mps(self) -> float:
        """Norm of the linear velocity, m/s."""
        return float(np.linalg.norm(self.linear))

    def is_zero(self) -> bool:
        return self.speed_mps == 0.0 and self.yaw_rate_radps == 0.0

    @classmethod
    def from_linear(cls, linear, yaw_rate_radps: float = 0.0) -> "VelocityCommand":
        """Command from a (3,) linear velocity, m/s."""
        v = np.asarray(linear, dtype=float).reshape(3)
        return cls(float(v[0]), float(v[1]), float(v[2]), float(yaw_rate_radps))


#: The command that stops and holds the vehicle where it is.
HOVER = VelocityCommand()


@dataclass(frozen=True, eq=False)
class StateEstimate:
    """The vehicle's state estimate as one datagram (or one set of messages) delivered it.

    Attributes
    ----------
    received_s : float
        Arrival time on the client's monotonic clock, seconds.
    position : ndarray, shape (3,)
        Odometry frame, metres (a Tello's x, y are dead-reckoned from its
        reported speeds, its z is its height above the take-off point).
    velocity : ndarray, shape (3,)
        Odometry frame, m/s.
    rotation : ndarray, shape (3, 3)
        Body-to-odometry rotation.
    body_rates : ndarray, shape (3,)
        Body frame, rad/s (zeros where the vehicle does not report them: a Tello).
    vehicle_time_s : float
        The vehicle's own clock, seconds; NaN where it reports none.
    battery_pct : float
        Battery charge, percent; NaN where unknown.
    """

    received_s: float
    position: np.ndarray
    velocity: np.ndarray
    rotation: np.ndarray
    body_rates: np.ndarray = field(default_factory=lambda: np.zeros(3))
    vehicle_time_s: float = math.nan
    battery_pct: float = math.nan

    @property
    def yaw_rad(self) -> float:
        """Heading of body x in the odometry frame, rad (counter-clockwise from x)."""
        return math.atan2(float(self.rotation[1, 0]), float(self.rotation[0, 0]))

    def age_s(self, now_s: float) -> float:
        """Seconds since the estimate arrived."""
        return now_s - self.received_s

    def to_vehicle_state(self) -> VehicleState:
        """The estimate as the flight code's :class:`VehicleState`, timed by its arrival."""
        return VehicleState(time_s=self.received_s, position=self.position.copy(),
                            velocity=self.velocity.copy(), rotation=self.rotation.copy(),
                            body_rates=self.body_rates.copy())
