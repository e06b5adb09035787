"""The front camera, rigidly mounted on the body, and the frames it delivers.

The camera frame is OpenCV's (x right, y down, z forward) and the body frame
rotorpy's (x forward, y left, z up), so a camera looking straight ahead has
``R_body_camera`` with columns ``(-y_B, -z_B, x_B)``. A frame carries only
what a real camera delivers: its index, time and image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gapflyt.constants import CAMERA_FRAME_RATE_HZ
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, Pose, rotation_about_axis
from gapflyt.vehicle.state import VehicleState

__all__ = ["R_BODY_FROM_CAMERA", "DEFAULT_CAMERA_UPTILT_DEG", "camera_rotation", "CameraMount", "CameraFrame"]

#: Camera-to-body rotation of a camera looking along body x (columns: camera x, y, z in body axes).
R_BODY_FROM_CAMERA = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])

#: Default upward tilt of the camera, degrees. The vehicle pitches nose-down
#: by 10-20° while it accelerates towards the gap and against the rotor drag
#: at speed; a camera tilted up like a racing quadrotor's keeps the gap in its
#: 50° vertical field of view during the approach.
DEFAULT_CAMERA_UPTILT_DEG = 8.0


def camera_rotation(uptilt_deg: float = DEFAULT_CAMERA_UPTILT_DEG) -> np.ndarray:
    """Camera-to-body rotation of a forward camera tilted up by `uptilt_deg` degrees."""
    # Tilting up is a negative rotation about body y (left): x turns towards +z.
    return rotation_about_axis((0.0, 1.0, 0.0), -float(uptilt_deg)) @ R_BODY_FROM_CAMERA


@dataclass(frozen=True, eq=False)
class CameraMount:
    """Intrinsics and extrinsics of the onboard camera.

    Parameters
    ----------
    camera : PinholeCamera
        Intrinsics; default 576×384 px, 70° horizontal field of view.
    position_body_m : array_like, shape (3,)
        Optical centre in the body frame, metres (default: at the nose).
    rotation_body_camera : array_like, shape (3, 3)
        Camera-to-body rotation; default looking ahead, tilted up by
        :data:`DEFAULT_CAMERA_UPTILT_DEG`.
    frame_rate_hz : float
        Frames per second (the Bebop 2 streams 30 Hz to the TX2).
    """

    camera: PinholeCamera = field(default_factory=PinholeCamera.from_hfov)
    position_body_m: np.ndarray = field(default_factory=lambda: np.array([0.10, 0.0, 0.0]))
    rotation_body_camera: np.ndarray = field(default_factory=camera_rotation)
    frame_rate_hz: float = CAMERA_FRAME_RATE_HZ

    def __post_init__(self):
        if not isinstance(self.camera, PinholeCamera):
            raise InvalidInputError(f"camera must be a PinholeCamera, got {type(self.camera).__name__}")
        pos = np.asarray(self.position_body_m, dtype=float)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise InvalidInputError(f"position_body_m must be three finite numbers, got {self.position_body_m!r}")
        object.__setattr__(self, "position_body_m", pos)
        # Pose validates the rotation.
        object.__setattr__(self, "rotation_body_camera", Pose(np.zeros(3), self.rotation_body_camera).rotation)
        if not (math.isfinite(self.frame_rate_hz) and self.frame_rate_hz > 0):
            raise InvalidInputError(f"frame_rate_hz must be positive, got {self.frame_rate_hz!r}")

    def pose(self, position, rotation_world_body) -> Pose:
        """Camera pose for a body at `position` (3,) with body-to-world rotation (3, 3)."""
        r = np.asarray(rotation_world_body, dtype=float)
        return Pose(np.asarray(position, dtype=float) + r @ self.position_body_m, r @ self.rotation_body_camera)

    @property
    def uptilt_deg(self) -> float:
        """Upward tilt of the optical axis from the body's x-y plane, degrees."""
        axis = self.rotation_body_camera[:, 2]
        return math.degrees(math.asin(float(np.clip(axis[2], -1.0, 1.0))))

    def pose_of(self, state: VehicleState) -> Pose:
        """Camera pose of the vehicle in `state`."""
        return self.pose(state.position, state.rotation)


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """One onboard frame: what the vehicle's computer receives from its camera.

    It holds no ground truth: a simulator keeps the true pose and gap mask
    of the frame apart (:class:`gapflyt.sim.sensors.FrameTruth`), for the
    harness alone.

    Attributes
    ----------
    index : int
        0, 1, 2, ... in capture order.
    time_s : float
        Capture time, seconds.
    image : ndarray of uint8, shape (H, W, 3)
        RGB image.
    """

    index: int
    time_s: float
    image: np.ndarray
