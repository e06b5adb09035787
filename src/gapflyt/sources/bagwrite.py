"""Writing ROS 1 and ROS 2 bags with standard message types, through rosbags' writers.

The output kind follows the path's ending:

``flight.bag``   a ROS 1 bag file;
``flight.mcap``  a ROS 2 bag *folder* ``flight.mcap/`` holding ``flight.mcap`` and
                 ``metadata.yaml`` (rosbags' MCAP storage plugin);
``flight.db3``   likewise with the SQLite 3 storage plugin.

A bag is written under a hidden temporary name beside `path` and renamed
when the writer closes without error, so a failed write leaves nothing
half-written at `path`.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from gapflyt._shared.validation import check_integer, check_real
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import check_rotation
from gapflyt.sources.bagread import require_rosbags
from gapflyt.sources.calibration import CameraCalibration
from gapflyt.sources.frame import Frame
from gapflyt.sources.imagemsg import encode_compressed_image, encode_raw_image

__all__ = ["DEFAULT_START_NS", "BAG_WRITE_SUFFIXES", "BagWriter", "write_bag"]

#: Stamp of time 0 in written bags, nanoseconds since the epoch (2023-11-14
#: 22:13:20 UTC): fixed, so a recording is the same bytes run after run, and
#: non-zero, as ROS tools take a zero stamp for "unset".
DEFAULT_START_NS = 1_700_000_000 * 1_000_000_000

#: Endings that :class:`BagWriter` writes, and the storage of each.
BAG_WRITE_SUFFIXES = {".bag": "ros1", ".mcap": "mcap", ".db3": "sqlite3"}

_UNKNOWN_COVARIANCE = np.array([-1.0] + [0.0] * 8)  # REP 145: "not provided"


def _quaternion(rotation) -> np.ndarray:
    """ROS quaternion ``x, y, z, w`` of a rotation matrix (3, 3), or a quaternion (4,) as given (unit norm)."""
    arr = np.asarray(rotation, dtype=float)
    if arr.shape == (4,):
        norm = float(np.linalg.norm(arr))
        if not (np.all(np.isfinite(arr)) and abs(norm - 1.0) < 1e-6):
            raise InvalidInputError(f"a quaternion must be 4 finite numbers of unit norm, got {rotation!r}")
        return arr
    return Rotation.from_matrix(check_rotation(rotation, "rotation")).as_quat()


def _vector3(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be 3 finite numbers, got {value!r}")
    return arr


class BagWriter:
    """Streaming writer of a ROS bag; use it as a context manager.

    Parameters
    ----------
    path : str or Path
        Ends in ``.bag``, ``.mcap`` or ``.db3`` (see the module docstring).
    start_ns : int
        Stamp of ``time_s == 0``, nanoseconds.
    overwrite : bool
        Replace an existing bag at `path` once the new one is complete.

    Every ``write_*`` method takes the message time `time_s` (seconds from
    `start_ns`, >= 0), used for both the header stamp and the receive time.

    Examples
    --------
    >>> with BagWriter("flight.mcap") as bag:                  # doctest: +SKIP
    ...     bag.write_image("/camera/image_raw", 0.0, rgb)
    ...     bag.write_odometry("/odom", 0.0, position, rotation)
    """

    def __init__(self, path, *, start_ns: int = DEFAULT_START_NS, overwrite: bool = False):
        self.path = Path(path)
        storage = BAG_WRITE_SUFFIXES.get(self.path.suffix.lower())
        if storage is None:
            raise InvalidInputError(
                f"a bag path must end in {', '.join(BAG_WRITE_SUFFIXES)}, got {self.path.name!r}")
        if self.path.exists() and not overwrite:
            raise InvalidInputError(f"{self.path} exists already; not overwriting it")
        self.start_ns = check_integer(start_ns, "start_ns", 0)
        self.storage = storage
        self._staging = self.path.parent / f".{self.path.name}.partial-{os.getpid()}"
        self._writer = None
        self._connections: dict[tuple[str, str], object] = {}
        self._typestore = None

    # -- lifetime ---------------------------------------------------------------------------
    def __enter__(self) -> "BagWriter":
        require_rosbags()
        from rosbags.typesys import Stores, get_typestore

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._discard()  # left over by a crashed run of this process id
        if self.storage == "ros1":
            from rosbags.rosbag1 import Writer as Writer1

            self._typestore = get_typestore(Stores.ROS1_NOETIC)
            self._writer = Writer1(self._staging)
        else:
            from rosbags.rosbag2 import StoragePlugin
            from rosbags.rosbag2 import Writer as Writer2

            self._typestore = get_typestore(Stores.ROS2_HUMBLE)
            plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
            self._staging.mkdir()
            # The storage file is named after its folder: stage as <staging>/<stem>.
            self._writer = Writer2(self._staging / self.path.stem, version=Writer2.VERSION_LATEST,
                                   storage_plugin=plugin)
        self._writer.open()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        complete = exc_type is None
        try:
            self._writer.close()
        except Exception:
            complete = False
            raise
        finally:
            self._writer = None
            if complete:
                self._publish()
            else:
                self._discard()

    def _discard(self) -> None:
        if self._staging.is_dir():
            shutil.rmtree(self._staging)
        elif self._staging.exists():
            self._staging.unlink()

    def _publish(self) -> None:
        done = self._staging if self.storage == "ros1" else self._staging / self.path.stem
        if self.path.exists():
            shutil.rmtree(self.path) if self.path.is_dir() else self.path.unlink()
        os.replace(done, self.path)
        if self._staging.exists():
            self._staging.rmdir()

    # -- plumbing ---------------------------------------------------------------------------
    def _types(self):
        return self._typestore.types

    def _stamp(self, time_s: float) -> int:
        return self.start_ns + int(round(check_real(time_s, "time_s", 0.0) * 1e9))

    def _header(self, stamp_ns: int, frame_id: str):
        T = self._types()
        time = T["builtin_interfaces/msg/Time"](sec=stamp_ns // 1_000_000_000,
                                                nanosec=stamp_ns % 1_000_000_000)
        if self.storage == "ros1":
            return T["std_msgs/msg/Header"](seq=0, stamp=time, frame_id=frame_id)
        return T["std_msgs/msg/Header"](stamp=time, frame_id=frame_id)

    def _write(self, topic: str, msgtype: str, stamp_ns: int, msg) -> None:
        if self._writer is None:
            raise InvalidInputError("BagWriter is not open; use it in a with statement")
        key = (topic, msgtype)
        if key not in self._connections:
            self._connections[key] = self._writer.add_connection(topic, msgtype, typestore=self._typestore)
        if self.storage == "ros1":
            data = self._typestore.serialize_ros1(msg, msgtype)
        else:
            data = self._typestore.serialize_cdr(msg, msgtype)
        self._writer.write(self._connections[key], stamp_ns, data)

    def _pose_parts(self, position, rotation):
        T = self._types()
        q = _quaternion(rotation)
        point = T["geometry_msgs/msg/Point"](*_vector3(position, "position"))
        quat = T["geometry_msgs/msg/Quaternion"](*q)
        return T["geometry_msgs/msg/Pose"](position=point, orientation=quat)

    def _vector3_msg(self, value, name: str):
        return self._types()["geometry_msgs/msg/Vector3"](*_vector3(value, name))

    # -- messages ---------------------------------------------------------------------------
    def write_image(self, topic: str, time_s: float, image: np.ndarray, *, encoding: str = "rgb8",
                    frame_id: str = "camera") -> None:
        """``sensor_msgs/Image`` of an RGB (or, for ``mono*``, gray) uint8 image, in `encoding`."""
        stamp = self._stamp(time_s)
        height, width, step, data = encode_raw_image(image, encoding)
        msg = self._types()["sensor_msgs/msg/Image"](
            header=self._header(stamp, frame_id), height=height, width=width, encoding=encoding,
            is_bigendian=0, step=step, data=np.frombuffer(data, np.uint8))
        self._write(topic, "sensor_msgs/msg/Image", stamp, msg)

    def write_compressed_image(self, topic: str, time_s: float, image: np.ndarray, *,
                               fmt: str = "jpeg", frame_id: str = "camera") -> None:
        """``sensor_msgs/CompressedImage`` (``fmt`` "jpeg" or "png") of an RGB or gray image."""
        stamp = self._stamp(time_s)
        data = encode_compressed_image(image, fmt)
        msg = self._types()["sensor_msgs/msg/CompressedImage"](
            header=self._header(stamp, frame_id), format=fmt, data=np.frombuffer(data, np.uint8))
        self._write(topic, "sensor_msgs/msg/CompressedImage", stamp, msg)

    def write_camera_info(self, topic: str, time_s: float, calibration: CameraCalibration, *,
                          frame_id: str = "camera") -> None:
        """``sensor_msgs/CameraInfo`` of `calibration` (R identity, P = [K | 0])."""
        stamp = self._stamp(time_s)
        T = self._types()
        K = np.array(calibration.K, dtype=float)
        P = np.hstack([K, np.zeros((3, 1))])
        fields = {"K": K.ravel(), "D": np.array(calibration.distortion, float),
                  "R": np.eye(3).ravel(), "P": P.ravel()}
        if self.storage != "ros1":
            fields = {name.lower(): value for name, value in fields.items()}
        roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                   do_rectify=False)
        msg = T["sensor_msgs/msg/CameraInfo"](
            header=self._header(stamp, frame_id), height=calibration.height, width=calibration.width,
            distortion_model=calibration.model, binning_x=0, binning_y=0, roi=roi, **fields)
        self._write(topic, "sensor_msgs/msg/CameraInfo", stamp, msg)

    def write_odometry(self, topic: str, time_s: float, position, rotation, *, velocity=None,
                       body_rates=None, body_velocity=None, frame_id: str = "odom",
                       child_frame_id: str = "base_link") -> None:
        """``nav_msgs/Odometry``: body pose in `frame_id`; `velocity` (world, m/s) stored in the body frame.

        `rotation` is a body-to-world matrix (3, 3) or a quaternion ``x, y, z, w``
        (4,), written as given; `body_velocity` (body frame, m/s), written as
        given, replaces `velocity`, so that a recorded estimate is stored bit for bit.
        """
        stamp = self._stamp(time_s)
        T = self._types()
        if velocity is not None and body_velocity is not None:
            raise InvalidInputError("give velocity (world) or body_velocity (body frame), not both")
        rot = Rotation.from_quat(_quaternion(rotation)).as_matrix()
        linear = np.zeros(3) if velocity is None else rot.T @ _vector3(velocity, "velocity")
        if body_velocity is not None:
            linear = _vector3(body_velocity, "body_velocity")
        angular = np.zeros(3) if body_rates is None else _vector3(body_rates, "body_rates")
        twist = T["geometry_msgs/msg/Twist"](linear=self._vector3_msg(linear, "velocity"),
                                             angular=self._vector3_msg(angular, "body_rates"))
        msg = T["nav_msgs/msg/Odometry"](
            header=self._header(stamp, frame_id), child_frame_id=child_frame_id,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=self._pose_parts(position, rotation),
                                                           covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)))
        self._write(topic, "nav_msgs/msg/Odometry", stamp, msg)

    def write_pose(self, topic: str, time_s: float, position, rotation, *, frame_id: str = "odom") -> None:
        """``geometry_msgs/PoseStamped`` of the body pose."""
        stamp = self._stamp(time_s)
        msg = self._types()["geometry_msgs/msg/PoseStamped"](
            header=self._header(stamp, frame_id), pose=self._pose_parts(position, rotation))
        self._write(topic, "geometry_msgs/msg/PoseStamped", stamp, msg)

    def write_imu(self, topic: str, time_s: float, rotation, *, body_rates=None,
                  linear_acceleration=None, frame_id: str = "base_link") -> None:
        """``sensor_msgs/Imu`` with the attitude (matrix or quaternion); no rates or acceleration: "not provided"."""
        stamp = self._stamp(time_s)
        T = self._types()
        q = _quaternion(rotation)
        msg = T["sensor_msgs/msg/Imu"](
            header=self._header(stamp, frame_id), orientation=T["geometry_msgs/msg/Quaternion"](*q),
            orientation_covariance=np.zeros(9),
            angular_velocity=self._vector3_msg(np.zeros(3) if body_rates is None else body_rates, "body_rates"),
            angular_velocity_covariance=_UNKNOWN_COVARIANCE if body_rates is None else np.zeros(9),
            linear_acceleration=self._vector3_msg(
                np.zeros(3) if linear_acceleration is None else linear_acceleration, "linear_acceleration"),
            linear_acceleration_covariance=_UNKNOWN_COVARIANCE if linear_acceleration is None else np.zeros(9))
        self._write(topic, "sensor_msgs/msg/Imu", stamp, msg)

    def write_twist(self, topic: str, time_s: float, linear, angular=(0.0, 0.0, 0.0), *,
                    frame_id: str | None = None) -> None:
        """``geometry_msgs/Twist`` (``cmd_vel``): linear m/s and angular rad/s.

        With `frame_id`, a ``geometry_msgs/TwistStamped`` whose header names the frame of the velocities.
        """
        T = self._types()
        stamp = self._stamp(time_s)
        msg = T["geometry_msgs/msg/Twist"](
            linear=self._vector3_msg(linear, "linear"), angular=self._vector3_msg(angular, "angular"))
        if frame_id is None:
            self._write(topic, "geometry_msgs/msg/Twist", stamp, msg)
            return
        stamped = T["geometry_msgs/msg/TwistStamped"](header=self._header(stamp, frame_id), twist=msg)
        self._write(topic, "geometry_msgs/msg/TwistStamped", stamp, stamped)

    def write_quaternion(self, topic: str, time_s: float, rotation, *, frame_id: str = "odom") -> None:
        """``geometry_msgs/QuaternionStamped``: an attitude (matrix or quaternion ``x, y, z, w``) in `frame_id`."""
        stamp = self._stamp(time_s)
        T = self._types()
        msg = T["geometry_msgs/msg/QuaternionStamped"](
            header=self._header(stamp, frame_id), quaternion=T["geometry_msgs/msg/Quaternion"](*_quaternion(rotation)))
        self._write(topic, "geometry_msgs/msg/QuaternionStamped", stamp, msg)

    def write_wrench(self, topic: str, time_s: float, force, torque=(0.0, 0.0, 0.0), *,
                     frame_id: str = "base_link") -> None:
        """``geometry_msgs/WrenchStamped``: force (N) and torque (N m) in `frame_id`."""
        stamp = self._stamp(time_s)
        T = self._types()
        wrench = T["geometry_msgs/msg/Wrench"](force=self._vector3_msg(force, "force"),
                                               torque=self._vector3_msg(torque, "torque"))
        msg = T["geometry_msgs/msg/WrenchStamped"](header=self._header(stamp, frame_id), wrench=wrench)
        self._write(topic, "geometry_msgs/msg/WrenchStamped", stamp, msg)

    def write_string(self, topic: str, time_s: float, text: str) -> None:
        """``std_msgs/String``: text such as a JSON document of settings or an event name."""
        if not isinstance(text, str):
            raise InvalidInputError(f"text must be a str, got {type(text).__name__}")
        msg = self._types()["std_msgs/msg/String"](data=text)
        self._write(topic, "std_msgs/msg/String", self._stamp(time_s), msg)


def write_bag(path, frames: Iterable[Frame], *, calibration: CameraCalibration | None = None,
              image_topic: str = "/camera/image_raw", encoding: str = "rgb8",
              compressed: str | None = None, odometry_topic: str = "/odom", imu_topic: str = "/imu",
              camera_info_topic: str = "/camera/camera_info", twists=(), twist_topic: str = "/cmd_vel",
              start_ns: int = DEFAULT_START_NS, overwrite: bool = False) -> Path:
    """Write frames, with their odometry and attitude, as a ROS bag.

    Parameters
    ----------
    path : str or Path
        ``.bag``, ``.mcap`` or ``.db3`` (see the module docstring).
    frames : iterable of Frame
        Each needs a ``time_s`` (seconds >= 0). Its image goes to
        `image_topic`; its ``odometry`` (if any) to `odometry_topic` as
        ``nav_msgs/Odometry`` and its ``attitude`` to `imu_topic` as
        ``sensor_msgs/Imu``, both at their own times.
    calibration : CameraCalibration, optional
        Written as ``camera_info`` with every image.
    encoding : str
        Raw image encoding (``rgb8``, ``bgr8``, ``mono8``, ``mono16``, ``bayer_*8``).
    compressed : {"jpeg", "png"}, optional
        Write ``sensor_msgs/CompressedImage`` instead of raw images.
    twists : iterable of (time_s, linear (3,), angular (3,))
        Velocity commands, written as ``geometry_msgs/Twist`` on `twist_topic`.

    Returns
    -------
    Path
        `path`.
    """
    with BagWriter(path, start_ns=start_ns, overwrite=overwrite) as bag:
        for frame in frames:
            if frame.time_s is None:
                raise InvalidInputError(f"frame {frame.index} has no time_s; a bag needs frame times")
            if compressed:
                bag.write_compressed_image(image_topic, frame.time_s, frame.image, fmt=compressed)
            else:
                bag.write_image(image_topic, frame.time_s, frame.image, encoding=encoding)
            if calibration is not None:
                bag.write_camera_info(camera_info_topic, frame.time_s, calibration)
            if frame.odometry is not None:
                odo = frame.odometry
                bag.write_odometry(odometry_topic, odo.time_s, odo.position, odo.rotation,
                                   velocity=odo.velocity, body_rates=odo.body_rates)
            if frame.attitude is not None:
                bag.write_imu(imu_topic, frame.attitude.time_s, frame.attitude.rotation,
                              body_rates=frame.attitude.body_rates)
        for time_s, linear, angular in twists:
            bag.write_twist(twist_topic, time_s, linear, angular)
    return Path(path)
