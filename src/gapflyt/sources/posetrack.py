"""Recorded poses over time (odometry or IMU attitude) and their matching to image times."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from gapflyt.errors import InvalidInputError
from gapflyt.sources.frame import PoseEstimate

__all__ = ["MAX_MATCH_OFFSET_S", "PoseTrack", "rotations_from_quaternions"]

#: Largest |time offset| between an image and the pose matched to it, seconds.
#: Beyond it a frame gets no pose rather than a stale one; it is well above
#: half the period of a 5 Hz odometry.
MAX_MATCH_OFFSET_S = 0.2

_NS_PER_S = 1e9


def rotations_from_quaternions(xyzw: np.ndarray, topic: str) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of ROS quaternions (N, 4) in ``x, y, z, w`` order.

    Raises
    ------
    InvalidInputError
        If a quaternion is zero or not finite (the message names `topic`).
    """
    q = np.asarray(xyzw, dtype=float).reshape(-1, 4)
    norms = np.linalg.norm(q, axis=1)
    bad = ~np.isfinite(norms) | (norms < 1e-9)
    if np.any(bad):
        raise InvalidInputError(
            f"{topic} holds {int(bad.sum())} zero or non-finite orientation quaternion(s), "
            f"e.g. message {int(np.argmax(bad))}")
    return Rotation.from_quat(q / norms[:, None]).as_matrix()


@dataclass(frozen=True, eq=False)
class PoseTrack:
    """Poses of one topic, sorted by stamp.

    Attributes
    ----------
    topic : str
    stamps_ns : ndarray of int64, shape (N,)
        Stamps, nanoseconds, increasing.
    rotations : ndarray, shape (N, 3, 3)
        Body-to-world rotations.
    positions, velocities, body_rates : ndarray, shape (N, 3), or None
        World position (m), world velocity (m/s), body angular rate (rad/s),
        when the messages carry them.
    """

    topic: str
    stamps_ns: np.ndarray
    rotations: np.ndarray
    positions: np.ndarray | None = None
    velocities: np.ndarray | None = None
    body_rates: np.ndarray | None = None

    def __post_init__(self):
        stamps = np.asarray(self.stamps_ns, dtype=np.int64)
        if stamps.ndim != 1 or stamps.size == 0:
            raise InvalidInputError(f"{self.topic} has no messages")
        order = np.argsort(stamps, kind="stable")
        object.__setattr__(self, "stamps_ns", stamps[order])
        for name in ("rotations", "positions", "velocities", "body_rates"):
            value = getattr(self, name)
            if value is not None:
                value = np.asarray(value, dtype=float)
                if value.shape[0] != stamps.size:
                    raise InvalidInputError(
                        f"{self.topic}: {name} has {value.shape[0]} rows for {stamps.size} stamps")
                object.__setattr__(self, name, value[order])

    def describe(self, origin_ns: int) -> str:
        """``"/odom: 120 messages from 0.01 s to 11.9 s"`` on the clock starting at `origin_ns`."""
        first, last = (self.stamps_ns[[0, -1]] - origin_ns) / _NS_PER_S
        return f"{self.topic}: {self.stamps_ns.size} messages from {first:.3f} s to {last:.3f} s"

    def check_overlap(self, image_stamps_ns: np.ndarray, origin_ns: int,
                      max_offset_s: float = MAX_MATCH_OFFSET_S) -> None:
        """Raise unless this track covers some of the images' time span.

        Raises
        ------
        InvalidInputError
            When every image lies more than `max_offset_s` before the first
            pose or after the last one.
        """
        stamps = np.asarray(image_stamps_ns, dtype=np.int64)
        lo = self.stamps_ns[0] - max_offset_s * _NS_PER_S
        hi = self.stamps_ns[-1] + max_offset_s * _NS_PER_S
        if stamps.size and (stamps.max() < lo or stamps.min() > hi):
            first, last = (stamps.min() - origin_ns) / _NS_PER_S, (stamps.max() - origin_ns) / _NS_PER_S
            raise InvalidInputError(
                f"the recorded poses do not overlap the images in time: {self.describe(origin_ns)}, "
                f"but the selected images span {first:.3f} s to {last:.3f} s")

    def nearest(self, stamp_ns: int, origin_ns: int,
                max_offset_s: float = MAX_MATCH_OFFSET_S) -> PoseEstimate | None:
        """The pose nearest in time to `stamp_ns`, or None if it is more than `max_offset_s` away.

        Times in the result are seconds on the clock starting at `origin_ns`.
        """
        i = int(np.searchsorted(self.stamps_ns, stamp_ns))
        candidates = [j for j in (i - 1, i) if 0 <= j < self.stamps_ns.size]
        j = min(candidates, key=lambda k: abs(int(self.stamps_ns[k]) - int(stamp_ns)))
        offset_s = (int(self.stamps_ns[j]) - int(stamp_ns)) / _NS_PER_S
        if abs(offset_s) > max_offset_s:
            return None

        def row(values):
            return None if values is None else values[j]

        return PoseEstimate(
            time_s=(int(self.stamps_ns[j]) - origin_ns) / _NS_PER_S, offset_s=offset_s,
            rotation=self.rotations[j], position=row(self.positions),
            velocity=row(self.velocities), body_rates=row(self.body_rates), topic=self.topic,
        )
