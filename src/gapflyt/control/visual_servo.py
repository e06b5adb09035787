"""PID visual servoing on the image error between the body centre's projection and the safe point.

GapFlyt Sec. III-C: the x component of the error is driven to zero by the
roll (or, through the Bebop's velocity interface, the lateral velocity), the y
component by the thrust (or the vertical velocity); the forward speed is a
separate set-point. The pixel error is scaled by the estimated wall depth
(``e_m = e_px Z / f``), so the loop gain does not grow as the wall comes
closer and one set of gains works from 3 m to the gap.

Two controllers share the PID pair:

``VisualServoVelocityPID``  cmd_vel: lateral and vertical velocity, forward speed along the heading
``VisualServoAttitudePID``  cmd_ctatt: roll and collective thrust as in the paper, pitch from the forward speed

References
----------
.. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
   "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
   For Quadrotor Flight", IEEE RA-L 2018, Sec. III-C.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from gapflyt.constants import CAMERA_FRAME_RATE_HZ, GRAVITY_MPS2
from gapflyt.control.controller_template import (
    GapServoControllerTemplate,
    Observation,
    level_axes,
)
from gapflyt.control.pid import PID
from gapflyt.errors import InvalidInputError
from gapflyt.vehicle.interface import CONTROL_ABSTRACTIONS

__all__ = ["VisualServoVelocityPID", "VisualServoAttitudePID", "velocity_hold_thrust_attitude", "make_visual_servo"]

#: Time step assumed for the first update after a reset, seconds (one frame of the camera's stream).
FIRST_STEP_S = 1.0 / CAMERA_FRAME_RATE_HZ


class _ImageErrorPID(GapServoControllerTemplate):
    """Two PIDs, on the rightward and upward wall error in metres."""

    def __init__(self, lateral: PID, vertical: PID):
        self.lateral = lateral
        self.vertical = vertical
        self._last_t: float | None = None

    def reset(self) -> None:
        self.lateral.reset()
        self.vertical.reset()
        self._last_t = None

    def _corrections(self, t: float, observation: Observation) -> tuple[float, float]:
        """(right, up) outputs of the PIDs; (0, 0) and reset memory when there is no target."""
        dt = FIRST_STEP_S if self._last_t is None or t <= self._last_t else t - self._last_t
        self._last_t = t
        if observation.target is None:
            self.lateral.reset()
            self.vertical.reset()
            return 0.0, 0.0
        right, down = observation.target.error_m
        return self.lateral.update(float(right), dt), self.vertical.update(-float(down), dt)


class VisualServoVelocityPID(_ImageErrorPID):
    """Visual servoing through velocity commands (the Bebop 2's ROS interface).

    Parameters
    ----------
    kp, ki, kd : float
        Gains from the wall error (metres) to velocity: 1/s, 1/s², dimensionless.
    max_lateral_speed_mps : float
        Limit on the lateral and on the vertical velocity, m/s.

    Notes
    -----
    Without a target the controller adds no correction and flies only the
    forward speed it is given; the mission gives 0 unless the vehicle is
    committed to the traverse.
    """

    control_abstraction = "cmd_vel"

    def __init__(self, kp: float = 2.2, ki: float = 0.6, kd: float = 0.12, max_lateral_speed_mps: float = 1.0):
        if not max_lateral_speed_mps > 0:
            raise InvalidInputError(f"max_lateral_speed_mps must be > 0, got {max_lateral_speed_mps!r}")
        super().__init__(
            PID(kp, ki, kd, output_limit=max_lateral_speed_mps, integral_limit=0.05, integrate_below=0.05),
            PID(kp, ki, kd, output_limit=max_lateral_speed_mps, integral_limit=0.05, integrate_below=0.05),
        )

    def update(self, t: float, observation: Observation, forward_speed_mps: float) -> dict:
        if not math.isfinite(forward_speed_mps):
            raise InvalidInputError(f"forward_speed_mps must be a finite number (negative: backwards), got {forward_speed_mps!r}")
        forward, right, up = level_axes(observation.odometry)
        v_right, v_up = self._corrections(t, observation)
        return {"cmd_v": forward_speed_mps * forward + v_right * right + v_up * up}


def velocity_hold_thrust_attitude(odometry, velocity_mps, mass_kg: float, gain_per_s: float = 3.0,
                                  max_tilt_deg: float = 20.0) -> dict:
    """cmd_ctatt command that flies the world velocity `velocity_mps` (3,), heading kept.

    ``a = k (v_des - v)``, tilt-limited; the attitude points the thrust along
    ``a + g z`` with the body x in the heading's vertical plane. The mission
    hovers and scans with it when the vehicle is flown by thrust and attitude.
    """
    forward, _, _ = level_axes(odometry)
    accel = gain_per_s * (np.asarray(velocity_mps, dtype=float) - odometry.velocity)
    horizontal = np.array([accel[0], accel[1], 0.0])
    limit = GRAVITY_MPS2 * math.tan(math.radians(max_tilt_deg))
    if np.linalg.norm(horizontal) > limit:
        horizontal *= limit / np.linalg.norm(horizontal)
    force = mass_kg * (horizontal + np.array([0.0, 0.0, GRAVITY_MPS2 + accel[2]]))
    b3 = force / np.linalg.norm(force)
    b2 = np.cross(b3, forward)
    b2 /= np.linalg.norm(b2)
    rotation = np.column_stack([np.cross(b2, b3), b2, b3])
    return {"cmd_thrust": float(np.linalg.norm(force)), "cmd_q": Rotation.from_matrix(rotation).as_quat()}


class VisualServoAttitudePID(_ImageErrorPID):
    """Visual servoing through roll, pitch and collective thrust (the paper's policy).

    Parameters
    ----------
    mass_kg : float
        Vehicle mass (hover thrust ``m g``).
    roll_gains : (kp, ki, kd)
        Wall error (m) to roll (rad).
    thrust_gains : (kp, ki, kd)
        Wall error (m) to vertical acceleration (m/s²), added to ``g``.
    pitch_per_mps : float
        Pitch (rad) per m/s of forward-speed error: the paper's empirically
        chosen pitch ``θ0`` becomes a proportional speed loop.
    max_tilt_deg : float
        Limit on roll and pitch, degrees.
    """

    control_abstraction = "cmd_ctatt"

    def __init__(self, mass_kg: float, roll_gains=(0.9, 0.5, 0.4), thrust_gains=(6.0, 2.0, 3.5),
                 pitch_per_mps: float = 0.12, max_tilt_deg: float = 20.0):
        if not (math.isfinite(mass_kg) and mass_kg > 0):
            raise InvalidInputError(f"mass_kg must be positive, got {mass_kg!r}")
        limit = math.radians(max_tilt_deg)
        super().__init__(PID(*roll_gains, output_limit=limit, integral_limit=0.1, integrate_below=0.05),
                         PID(*thrust_gains, output_limit=0.5 * GRAVITY_MPS2, integral_limit=0.1, integrate_below=0.05))
        self.mass_kg = float(mass_kg)
        self.pitch_per_mps = float(pitch_per_mps)
        self.max_tilt_rad = limit

    def update(self, t: float, observation: Observation, forward_speed_mps: float) -> dict:
        forward, right, _ = level_axes(observation.odometry)
        roll, lift = self._corrections(t, observation)
        velocity = observation.odometry.velocity
        pitch = float(np.clip(self.pitch_per_mps * (forward_speed_mps - velocity @ forward),
                              -self.max_tilt_rad, self.max_tilt_rad))
        if observation.target is None:
            # No target: hold the lateral and vertical velocity at zero.
            hold = velocity_hold_thrust_attitude(observation.odometry, forward_speed_mps * forward, self.mass_kg,
                                                 max_tilt_deg=math.degrees(self.max_tilt_rad))
            return hold
        yaw = math.atan2(forward[1], forward[0])
        q = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()
        thrust = self.mass_kg * (GRAVITY_MPS2 + lift) / (math.cos(roll) * math.cos(pitch))
        return {"cmd_thrust": thrust, "cmd_q": q}


def make_visual_servo(control_abstraction: str, mass_kg: float, max_tilt_deg: float) -> GapServoControllerTemplate:
    """The default visual servo for a vehicle's control abstraction.

    Parameters
    ----------
    control_abstraction : {"cmd_vel", "cmd_ctatt"}
        ``cmd_vel``: :class:`VisualServoVelocityPID`; ``cmd_ctatt``: :class:`VisualServoAttitudePID`.
    mass_kg : float
        Vehicle mass (thrust and attitude control only), kg.
    max_tilt_deg : float
        Tilt limit of the thrust-and-attitude servo, degrees.

    Returns
    -------
    GapServoControllerTemplate
    """
    if control_abstraction not in CONTROL_ABSTRACTIONS:
        raise InvalidInputError(
            f"control_abstraction must be one of {', '.join(CONTROL_ABSTRACTIONS)}, got {control_abstraction!r}")
    if control_abstraction == "cmd_vel":
        return VisualServoVelocityPID()
    return VisualServoAttitudePID(mass_kg, max_tilt_deg=max_tilt_deg)
