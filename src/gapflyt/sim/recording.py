"""Recording a simulated flight as a ROS bag: the data a real flight would leave, in standard messages.

:class:`FlightRecorder` is the harness's recorder
(``simulate_mission(..., recorder=...)``, ``gapflyt fly --record``). It
writes, through :class:`gapflyt.sources.BagWriter` (atomically: a failed
flight leaves no half-written bag):

=============================  ===============================  ====================================================
topic                          type                             what
=============================  ===============================  ====================================================
``/camera/image_raw``          ``sensor_msgs/Image`` (rgb8)     every frame the mission received
``/camera/camera_info``        ``sensor_msgs/CameraInfo``       the intrinsics, with every image
``/odom``                      ``nav_msgs/Odometry``            every estimate the mission received (physics rate)
``/imu``                       ``sensor_msgs/Imu``              attitude and body rates, same ticks
``/cmd_vel``                   ``geometry_msgs/TwistStamped``   the velocity command sent (world frame ``odom``;
                                                                ``cmd_vel`` control)
``/cmd_attitude``              ``geometry_msgs/                 the attitude commanded (body to ``odom``;
                               QuaternionStamped``              ``cmd_ctatt`` control)
``/cmd_thrust``                ``geometry_msgs/WrenchStamped``  the collective thrust commanded, N, as the force
                                                                along the body's z (``base_link``; ``cmd_ctatt``)
``/gapflyt/detection/mask``    ``sensor_msgs/Image`` (mono8)    each accepted detection's opening (255 inside)
``/gapflyt/recording``         ``std_msgs/String``              JSON: mission config, camera mount, seed, scene
``/gapflyt/events``            ``std_msgs/String``              ``missed_frame``: a frame was due and wanted but
                                                                could not be taken (the camera passed the wall)
=============================  ===============================  ====================================================

Odometry is written from :class:`~gapflyt.sim.odometry.OdometryMessage`
field by field, so the bag holds the estimate bit for bit and
:func:`gapflyt.sim.replay.replay_recording` can feed the mission exactly
what it flew on. Images are raw (a lossy encoding would change what the
replayed perception sees).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from gapflyt.mission.config import MissionConfig
from gapflyt.mission.state_machine import GapFlytMission
from gapflyt.sim.odometry import NS_PER_S, OdometryMessage
from gapflyt.sources.bagwrite import BagWriter
from gapflyt.sources.calibration import CameraCalibration
from gapflyt.vehicle.camera_mount import CameraFrame, CameraMount

__all__ = ["RECORDING_FORMAT", "TOPICS", "MISSED_FRAME_EVENT", "ODOMETRY_FRAME", "mount_to_dict",
           "FlightRecorder"]

#: Version tag of the ``/gapflyt/recording`` document.
RECORDING_FORMAT = "gapflyt-flight/1"

#: Topic of each recorded stream.
TOPICS = {
    "image": "/camera/image_raw", "camera_info": "/camera/camera_info", "odometry": "/odom", "imu": "/imu",
    "cmd_vel": "/cmd_vel", "cmd_attitude": "/cmd_attitude", "cmd_thrust": "/cmd_thrust",
    "detection": "/gapflyt/detection/mask", "recording": "/gapflyt/recording",
    "events": "/gapflyt/events",
}

#: Event text of a frame that was due and wanted but could not be taken.
MISSED_FRAME_EVENT = "missed_frame"

#: ROS frame of the world (REP 105's ``odom``) and of the camera.
ODOMETRY_FRAME = "odom"
CAMERA_FRAME = "camera"
BODY_FRAME = "base_link"


def mount_to_dict(mount: CameraMount) -> dict:
    """JSON-ready dict of a camera mount (intrinsics, extrinsics, frame rate); floats exact through JSON."""
    return {"camera": mount.camera.to_dict(), "position_body_m": mount.position_body_m.tolist(),
            "rotation_body_camera": mount.rotation_body_camera.tolist(), "frame_rate_hz": mount.frame_rate_hz}


def _calibration(mount: CameraMount) -> CameraCalibration:
    cam = mount.camera
    return CameraCalibration(cam.width, cam.height, cam.K, np.zeros(5), source="the simulated camera")


class FlightRecorder:
    """Writes one simulated flight as a ROS bag; the harness calls it at every tick and frame.

    Parameters
    ----------
    path : str or Path
        ``.mcap`` or ``.db3`` (a ROS 2 bag folder) or ``.bag`` (ROS 1).
    overwrite : bool
        Replace an existing bag at `path` once the new one is complete.

    Raises
    ------
    InvalidInputError
        For another ending, or an existing `path` without `overwrite`.
    """

    def __init__(self, path, *, overwrite: bool = False):
        self._bag = BagWriter(path, overwrite=overwrite)
        self.path = self._bag.path
        self._calibration: CameraCalibration | None = None
        self._detections = 0
        self.messages = 0

    def __enter__(self) -> "FlightRecorder":
        self._bag.__enter__()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self._bag.__exit__(exc_type, exc, tb)

    def start(self, config: MissionConfig, mount: CameraMount, *, record_frames: bool,
              extra: dict | None = None) -> None:
        """Write the recording's settings (``/gapflyt/recording``) at time 0, before the first tick."""
        self._calibration = _calibration(mount)
        document = {"format": RECORDING_FORMAT, "mission": dataclasses.asdict(config), "mount": mount_to_dict(mount),
                    "record_frames": bool(record_frames), "topics": TOPICS, **(extra or {})}
        self._bag.write_string(TOPICS["recording"], 0.0, json.dumps(document))
        self.messages += 1

    def odometry(self, message: OdometryMessage) -> None:
        """The estimate of one control tick, as odometry and IMU."""
        t = message.stamp_ns / NS_PER_S
        self._bag.write_odometry(TOPICS["odometry"], t, message.position, message.quaternion_xyzw,
                                 body_velocity=message.body_velocity, body_rates=message.body_rates,
                                 frame_id=ODOMETRY_FRAME)
        self._bag.write_imu(TOPICS["imu"], t, message.quaternion_xyzw, body_rates=message.body_rates)
        self.messages += 2

    def frame(self, frame: CameraFrame | None, time_s: float, mission: GapFlytMission) -> None:
        """A frame the mission received at `time_s` (None: missed), and a detection it accepted from it."""
        if frame is None:
            self._bag.write_string(TOPICS["events"], time_s, MISSED_FRAME_EVENT)
            self.messages += 1
        else:
            self._bag.write_image(TOPICS["image"], time_s, frame.image, frame_id=CAMERA_FRAME)
            self._bag.write_camera_info(TOPICS["camera_info"], time_s, self._calibration, frame_id=CAMERA_FRAME)
            self.messages += 2
        for detection in mission.detections[self._detections:]:
            mask = np.where(detection.opening, 255, 0).astype(np.uint8)
            self._bag.write_image(TOPICS["detection"], time_s, mask, encoding="mono8", frame_id=CAMERA_FRAME)
            self.messages += 1
        self._detections = len(mission.detections)

    def command(self, time_s: float, command: dict) -> None:
        """The command sent at this tick, in standard messages.

        ``cmd_vel``: the world velocity as a ``TwistStamped``. ``cmd_ctatt``:
        the attitude as a ``QuaternionStamped`` and the collective thrust as a
        ``WrenchStamped`` force along the body's z (what MAVROS's
        ``AttitudeTarget`` carries, in messages every ROS install has).
        """
        if "cmd_v" in command:
            self._bag.write_twist(TOPICS["cmd_vel"], time_s, command["cmd_v"], frame_id=ODOMETRY_FRAME)
            self.messages += 1
        if "cmd_q" in command:
            self._bag.write_quaternion(TOPICS["cmd_attitude"], time_s, np.asarray(command["cmd_q"], dtype=float),
                                       frame_id=ODOMETRY_FRAME)
            self._bag.write_wrench(TOPICS["cmd_thrust"], time_s, (0.0, 0.0, float(command["cmd_thrust"])),
                                   frame_id=BODY_FRAME)
            self.messages += 2
