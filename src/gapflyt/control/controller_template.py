"""The interface every gap-servoing controller implements (after rotorpy's controller template).

A controller is a class with ``reset()`` and ``update(t, observation, forward_speed_mps)``.
The mission calls ``update`` once per camera frame with an :class:`Observation`:
the frame, the odometry (the vehicle's state estimate) and, when the gap is
tracked, a :class:`ServoTarget`. The output is a dict of commands for the
vehicle's control abstraction, in the world frame, with rotorpy's keys:

    cmd_vel     {"cmd_v": (3,) m/s}
    cmd_ctatt   {"cmd_thrust": N, "cmd_q": (4,) body-to-world quaternion [x, y, z, w]}

A controller must hover (zero velocity, level attitude) when the observation
has no target: the vehicle never flies on blind.

References
----------
.. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
   "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
   For Quadrotor Flight", IEEE RA-L 2018, Sec. III-C.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gapflyt.vehicle.camera_mount import CameraFrame
from gapflyt.vehicle.state import VehicleState

__all__ = ["ServoTarget", "Observation", "GapServoControllerTemplate", "level_axes"]


@dataclass(frozen=True)
class ServoTarget:
    """What the image says about the gap in the current frame.

    Attributes
    ----------
    safe_point_px : (float, float)
        Tracked, filtered safe point, (x, y) pixels.
    body_point_px : (float, float)
        Projection of the body centre onto the image: where the wall point
        straight ahead of the centre of mass appears, (x, y) pixels.
    depth_m : float
        Estimated depth of the wall from the camera, metres.
    focal_px : float
        Focal length, pixels (turns pixel errors into angles).
    """

    safe_point_px: tuple[float, float]
    body_point_px: tuple[float, float]
    depth_m: float
    focal_px: float

    @property
    def error_px(self) -> np.ndarray:
        """``e = x_s - body point``, (x right, y down) pixels, shape (2,)."""
        return np.subtract(self.safe_point_px, self.body_point_px)

    @property
    def error_m(self) -> np.ndarray:
        """The image error scaled to the wall: (right, down) metres, shape (2,)."""
        return self.error_px * (self.depth_m / self.focal_px)


@dataclass(frozen=True, eq=False)
class Observation:
    """Input of a controller at one camera frame.

    Attributes
    ----------
    time_s : float
    frame : CameraFrame or None
        The onboard frame (index, time, image; no ground truth), None when
        no frame could be taken (camera at the wall).
    odometry : VehicleState
        The vehicle's state estimate, world frame.
    target : ServoTarget or None
        None when the gap is not tracked in this frame.
    """

    time_s: float
    frame: CameraFrame | None
    odometry: VehicleState
    target: ServoTarget | None


def level_axes(odometry: VehicleState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(forward, right, up) unit vectors of the vehicle's heading, level with the ground, world frame."""
    forward = np.array([odometry.forward_axis[0], odometry.forward_axis[1], 0.0])
    forward /= np.linalg.norm(forward)
    up = np.array([0.0, 0.0, 1.0])
    return forward, np.cross(forward, up), up


class GapServoControllerTemplate:
    """Template: subclass, set ``control_abstraction`` and implement ``reset`` and ``update``."""

    #: The vehicle control abstraction the commands are for.
    control_abstraction = "cmd_vel"

    def reset(self) -> None:
        """Forget the integral and derivative memory (a new approach begins)."""

    def update(self, t: float, observation: Observation, forward_speed_mps: float) -> dict:
        """Commands for the vehicle.

        Parameters
        ----------
        t : float
            Time, seconds.
        observation : Observation
        forward_speed_mps : float
            Desired speed along the heading, m/s (0 while aligning).

        Returns
        -------
        dict
            Keys of the control abstraction (see the module docstring).
        """
        return {"cmd_v": np.zeros(3)}
