"""Frames from real recordings: image files, videos, ROS 1 / ROS 2 bags, and camera calibration.

This layer sits just above :mod:`gapflyt.vehicle`; it reads recordings and
never knows the simulator. Everything a user can get wrong raises
:class:`~gapflyt.errors.InvalidInputError` with a message naming the
problem (exit status 2 in the CLI), and as much as possible is checked by
:func:`open_source` itself, before the first frame is read.

Reading
-------
>>> from gapflyt.sources import FrameSelection, open_source        # doctest: +SKIP
>>> source = open_source("flight.mcap", selection=FrameSelection(start=10, frames=30, step=2),
...                      topic="/camera/image_raw", calibration="camera.yaml")
>>> print("\\n".join(source.notes))       # what was read, chosen, assumed
>>> for frame in source:                  # lazily, one decoded frame at a time
...     frame.index, frame.time_s, frame.image           # RGB or gray uint8
...     frame.odometry, frame.attitude    # PoseEstimate or None, with .offset_s to the image
>>> camera = source.pinhole_camera(width, height)   # calibrated K, else the ideal pinhole

:func:`open_source` (``source.py``) dispatches on `spec`: several paths are
image files, one path is a glob, a folder of images, a video
(``.mp4``/``.avi``/``.mkv``/...), a bag (``.bag``, ``.db3``, ``.mcap``, a ROS
2 bag folder) or one image. It returns a :class:`FrameSource` with
``.source_kind`` (``"images"``, ``"video"``, ``"ros1"``, ``"ros2"``),
``.camera`` (a :class:`CameraCalibration`, or None for the ideal pinhole
assumption) and ``.notes``.

``frame``        :class:`Frame` (index, time_s, image, odometry, attitude) and
                 :class:`PoseEstimate` (a recorded estimate, never ground truth)
``selection``    :class:`FrameSelection` (start | start_time_s, frames, step) and
                 :func:`select`, the one place where a selection is applied
``files``        image lists, folders and globs in natural order (``frame2`` < ``frame10``)
``video``        PyAV decoding: :func:`open_video`, :func:`probe_video`, :func:`read_video_frames`
``bagread``      rosbags reading: :func:`open_bag`, :func:`bag_info` (``gapflyt bag info``),
                 :func:`scan_bag`, :func:`plan_bag_frames`, :func:`read_bag_frames`
``imagewire``    an image message's stamp, encoding, size and pixels (a view) read from its bytes
``mcapread``     an uncompressed MCAP file's messages as views of the memory-mapped file
``imagemsg``     ``sensor_msgs/Image`` encodings and ``CompressedImage`` to and from arrays
``posetrack``    :class:`PoseTrack`: recorded poses and nearest-in-time matching
``calibration``  :func:`load_calibration` (ROS camera_info YAML, OpenCV YAML, JSON),
                 :class:`CameraCalibration` (``.camera``, ``.undistort(image)``)
``bagwrite``     :class:`BagWriter` and :func:`write_bag` (for tests and ``fly --record``)
``bench``        :func:`bench_reading`: decoding + selection cost per frame

Writing
-------
>>> from gapflyt.sources import BagWriter                          # doctest: +SKIP
>>> with BagWriter("flight.mcap") as bag:    # .bag: ROS 1; .mcap/.db3: ROS 2 folder
...     bag.write_image("/camera/image_raw", t, rgb)
...     bag.write_camera_info("/camera/camera_info", t, calibration)
...     bag.write_odometry("/odom", t, position, rotation, velocity=v, body_rates=w)
...     bag.write_imu("/imu", t, rotation, body_rates=w)
...     bag.write_twist("/cmd_vel", t, linear, angular)
...     bag.write_quaternion("/cmd_attitude", t, q)            # and write_wrench, write_pose, write_string

Conventions: rotations are body-to-world with the ROS ``base_link`` axes (x
forward, y left, z up), as :class:`~gapflyt.vehicle.state.VehicleState`;
odometry velocities are turned from the body frame (ROS) to the world frame.
"""

from gapflyt.sources.bagread import BagInfo, TopicSummary, bag_info, is_bag
from gapflyt.sources.bagwrite import BagWriter, write_bag
from gapflyt.sources.calibration import CameraCalibration, calibration_from_camera_info, load_calibration
from gapflyt.sources.files import image_paths, natural_key
from gapflyt.sources.frame import Frame, PoseEstimate
from gapflyt.sources.selection import FrameSelection
from gapflyt.sources.source import SOURCE_KINDS, FrameSource, open_source
from gapflyt.sources.video import VideoInfo, probe_video

__all__ = [
    "BagInfo", "BagWriter", "CameraCalibration", "Frame", "FrameSelection", "FrameSource",
    "PoseEstimate", "SOURCE_KINDS", "TopicSummary", "VideoInfo", "bag_info",
    "calibration_from_camera_info", "image_paths", "is_bag", "load_calibration", "natural_key",
    "open_source", "probe_video", "write_bag",
]
