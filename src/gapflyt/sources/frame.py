"""The record every frame source yields: an image, its time, and the pose recorded with it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import check_rotation
from gapflyt.vehicle.state import VehicleState

__all__ = ["Frame", "PoseEstimate"]


def _optional_vector(value, name: str) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be 3 finite numbers, got {value!r}")
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class PoseEstimate:
    """A recorded pose or attitude estimate matched to one image.

    It is what the vehicle's own estimator (odometry, IMU) said at that time;
    never ground truth.

    Attributes
    ----------
    time_s : float
        Time of the estimate, seconds, on the same clock as :attr:`Frame.time_s`.
    offset_s : float
        ``time_s`` minus the image's time, seconds (negative: the estimate is older).
    rotation : ndarray, shape (3, 3)
        Body-to-world rotation (columns: body x forward, y left, z up, the ROS
        ``base_link`` convention, which is also :class:`~gapflyt.vehicle.state.VehicleState`'s).
    position : ndarray, shape (3,) or None
        Body origin in the world (odometry) frame, metres; None for an IMU
        attitude, which has no position.
    velocity : ndarray, shape (3,) or None
        World-frame velocity, m/s, when the recording has one.
    body_rates : ndarray, shape (3,) or None
        Angular velocity in the body frame, rad/s, when the recording has one.
    topic : str
        Where it came from (a bag topic), for messages.
    """

    time_s: float
    offset_s: float
    rotation: np.ndarray
    position: np.ndarray | None = None
    velocity: np.ndarray | None = None
    body_rates: np.ndarray | None = None
    topic: str = ""

    def __post_init__(self):
        rot = np.array(check_rotation(self.rotation, "rotation"), dtype=float)
        rot.flags.writeable = False
        object.__setattr__(self, "rotation", rot)
        for name in ("position", "velocity", "body_rates"):
            object.__setattr__(self, name, _optional_vector(getattr(self, name), name))

    def as_vehicle_state(self) -> VehicleState:
        """This estimate as a :class:`~gapflyt.vehicle.state.VehicleState`.

        Quantities the recording lacks (position for an IMU, velocity for a
        ``PoseStamped``, body rates) are NaN, so ``is_finite()`` tells a caller
        that the state is partial.
        """
        nan3 = np.full(3, np.nan)

        def pick(vec):
            return nan3.copy() if vec is None else np.array(vec)

        return VehicleState(
            time_s=float(self.time_s), position=pick(self.position), velocity=pick(self.velocity),
            rotation=np.array(self.rotation), body_rates=pick(self.body_rates),
        )


@dataclass(frozen=True, eq=False)
class Frame:
    """One frame read from a source.

    Attributes
    ----------
    index : int
        Position of the frame in the whole source (0-based, before selection),
        so ``--start 10`` yields a first frame with ``index == 10``.
    time_s : float or None
        Seconds: a video's presentation time (pts × time_base), a bag image's
        stamp relative to the bag's first image on that topic; None for image
        files, which carry no time.
    image : ndarray of uint8, shape (H, W, 3) RGB or (H, W) gray
    odometry : PoseEstimate or None
        Recorded odometry (``nav_msgs/Odometry`` or ``geometry_msgs/PoseStamped``)
        nearest in time, when the source has one within the matching tolerance.
    attitude : PoseEstimate or None
        Recorded IMU attitude (``sensor_msgs/Imu``) nearest in time, likewise.
    stamp_ns : int or None
        Absolute stamp of a bag message, nanoseconds; None elsewhere.
    name : str
        File name, or ``"<video>#<index>"`` / ``"<topic>#<index>"``, for messages.
    """

    index: int
    time_s: float | None
    image: np.ndarray
    odometry: PoseEstimate | None = None
    attitude: PoseEstimate | None = None
    stamp_ns: int | None = None
    name: str = ""

    @property
    def shape(self) -> tuple[int, int]:
        """Image size ``(height, width)``, pixels."""
        return tuple(self.image.shape[:2])
