"""The front camera, rigidly mounted on the body, and the sensor that renders its frames.

The camera frame is OpenCV's (x right, y down, z forward) and the body frame
rotorpy's (x forward, y left, z up), so a camera looking straight ahead has
``R_body_camera`` with columns ``(-y_B, -z_B, x_B)``. Frames are rendered
from the vehicle's true pose, so its attitude, drift and forward motion all
show in the images.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidInputError
from ..sim import Effects, PinholeCamera, Pose, Scene, render
from .quadrotor import VehicleState

__all__ = ["R_BODY_FROM_CAMERA", "CameraMount", "CameraFrame", "OnboardCamera"]

#: Camera-to-body rotation of a camera looking along body x (columns: camera x, y, z in body axes).
R_BODY_FROM_CAMERA = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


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
        Camera-to-body rotation.
    frame_rate_hz : float
        Frames per second (the Bebop 2 streams 30 Hz to the TX2).
    """

    camera: PinholeCamera = field(default_factory=PinholeCamera.from_hfov)
    position_body_m: np.ndarray = field(default_factory=lambda: np.array([0.10, 0.0, 0.0]))
    rotation_body_camera: np.ndarray = field(default_factory=lambda: R_BODY_FROM_CAMERA.copy())
    frame_rate_hz: float = 30.0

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

    def pose_of(self, state: VehicleState) -> Pose:
        """Camera pose of the vehicle in `state`."""
        return self.pose(state.position, state.rotation)


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """One onboard frame.

    Attributes
    ----------
    index : int
        0, 1, 2, ... in capture order.
    time_s : float
        Capture time, seconds.
    image : ndarray of uint8, shape (H, W, 3)
    pose : Pose
        True camera pose (for ground truth and plots; the mission uses odometry).
    gap_mask : ndarray of bool, shape (H, W)
        Ground-truth gap pixels (evaluation only).
    """

    index: int
    time_s: float
    image: np.ndarray
    pose: Pose
    gap_mask: np.ndarray


class OnboardCamera:
    """Renders the scene from the vehicle's true pose at the mount's frame rate.

    Parameters
    ----------
    scene : Scene
    mount : CameraMount
    effects : Effects, optional
        Sensor noise and blur (default: Gaussian noise of 2 grey levels).
    seed : int
        Frame ``k`` draws its noise from ``SeedSequence([seed, k])``.
    """

    def __init__(self, scene: Scene, mount: CameraMount | None = None, effects: Effects | None = None,
                 seed: int = 0):
        if not isinstance(scene, Scene):
            raise InvalidInputError(f"scene must be a Scene, got {type(scene).__name__}")
        self.scene = scene
        self.mount = mount or CameraMount()
        self.effects = Effects(noise_sigma=2.0) if effects is None else effects
        self.seed = int(seed)
        self.period_s = 1.0 / self.mount.frame_rate_hz
        self._next_time = 0.0
        self._count = 0

    def due(self, time_s: float) -> bool:
        """True when a frame is due at `time_s` (within half a microsecond of the schedule)."""
        return time_s + 5e-7 >= self._next_time

    def capture(self, state: VehicleState) -> CameraFrame | None:
        """Render the frame of `state` and advance the schedule.

        Returns None when the scene cannot be rendered from there (the camera
        has reached or passed the foreground wall).
        """
        self._next_time += self.period_s
        while self._next_time <= state.time_s:
            self._next_time += self.period_s
        pose = self.mount.pose_of(state)
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, self._count]))
        try:
            frame = render(self.scene, self.mount.camera, pose, self.effects, rng)
        except InvalidInputError:
            return None
        out = CameraFrame(self._count, state.time_s, frame.image, pose, frame.gap_mask)
        self._count += 1
        return out
