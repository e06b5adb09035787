"""One entry point for every kind of frame source: :func:`open_source`."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from gapflyt._shared.validation import check_real
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera
from gapflyt.sources.bagread import is_bag, plan_bag_frames, read_bag_frames, scan_bag
from gapflyt.sources.calibration import CameraCalibration, load_calibration
from gapflyt.sources.files import image_paths, is_glob, read_image_frames
from gapflyt.sources.frame import Frame
from gapflyt.sources.posetrack import MAX_MATCH_OFFSET_S
from gapflyt.sources.selection import FrameSelection, select
from gapflyt.sources.video import VIDEO_SUFFIXES, open_video, read_video_frames, video_info

__all__ = ["SOURCE_KINDS", "FrameSource", "open_source"]

#: Values of :attr:`FrameSource.source_kind`.
SOURCE_KINDS = ("images", "video", "ros1", "ros2")

PINHOLE_NOTE = ("no camera calibration: the camera is taken as an ideal pinhole without "
                "distortion, with the default field of view (PinholeCamera.from_hfov)")


class FrameSource:
    """Frames of an opened source, read lazily; iterate it (again) to read them.

    Build it with :func:`open_source`.

    Attributes
    ----------
    spec : str
        The source as given, for messages.
    source_kind : {"images", "video", "ros1", "ros2"}
    selection : FrameSelection
    camera : CameraCalibration or None
        The calibration in use (given, or a bag's ``camera_info``); None means
        an ideal pinhole is assumed, which :attr:`notes` says.
    undistorted : bool
        Whether the yielded images are undistorted with :attr:`camera`.
    notes : list of str
        What was read, chosen or assumed, in words, for the user.
    """

    def __init__(self, spec: str, source_kind: str, read: Callable[[], Iterator[Frame]],
                 selection: FrameSelection, camera: CameraCalibration | None, undistort: bool,
                 notes: list[str]):
        self.spec, self.source_kind, self.selection = spec, source_kind, selection
        self.camera = camera
        self.undistorted = bool(undistort and camera is not None and camera.has_distortion)
        self.notes = list(notes)
        self._read = read

    def __iter__(self) -> Iterator[Frame]:
        for frame in self._read():
            if self.camera is not None:
                self.camera.check_image_shape(frame.image.shape, f"the frames of {self.spec}")
                if self.undistorted:
                    frame = dataclasses.replace(frame, image=self.camera.undistort(frame.image))
            yield frame

    def pinhole_camera(self, width: int, height: int) -> PinholeCamera:
        """Intrinsics of the yielded images: the calibration's, else the ideal pinhole assumed."""
        if self.camera is not None:
            self.camera.check_image_shape((height, width), f"the frames of {self.spec}")
            return self.camera.camera
        return PinholeCamera.from_hfov(width, height)

    def __repr__(self) -> str:
        return f"FrameSource({self.spec!r}, kind={self.source_kind!r}, {self.selection.describe()})"


def _as_calibration(calibration) -> CameraCalibration | None:
    if calibration is None or isinstance(calibration, CameraCalibration):
        return calibration
    if isinstance(calibration, (str, Path)):
        return load_calibration(calibration)
    raise InvalidInputError(
        f"calibration must be a file path or a CameraCalibration, got {type(calibration).__name__}")


def _open_images(specs, selection: FrameSelection):
    paths = image_paths(specs)
    # Walk the selection over the names now, so start past the end fails before any read.
    list(select(selection, ((i, None, i) for i in range(len(paths))), f"the {len(paths)} image files"))
    notes = [f"{len(paths)} image files, first {paths[0].name}, last {paths[-1].name}"]
    return "images", (lambda: read_image_frames(paths, selection)), notes, None


def _open_video(path: Path, selection: FrameSelection):
    container = open_video(path)
    try:
        info = video_info(container)
    except Exception:
        container.close()
        raise
    past_start = info.frames is not None and selection.start is not None and selection.start >= info.frames
    past_time = (info.duration_s is not None and selection.start_time_s is not None
                 and selection.start_time_s > info.duration_s)
    if past_start or past_time:
        container.close()
        raise InvalidInputError(
            f"the selection ({selection.describe()}) is past the end of the video {path.name}, "
            f"which has {info.frames} frames over {info.duration_s:.3f} s")
    rate = f"{info.frame_rate_hz:.3g} fps" if info.frame_rate_hz else "unknown rate"
    notes = [f"video {path.name}: {info.width}x{info.height}, {info.codec}, {rate}, "
             f"{info.frames if info.frames is not None else 'unknown number of'} frames"]
    # The first reading takes over the container the probe opened; a later one opens the file again.
    unread = [container]
    return ("video", (lambda: read_video_frames(path, selection, unread.pop() if unread else None)), notes,
            (info.height, info.width))


def _open_bag(spec, selection, topic, odometry_topic, imu_topic, max_offset_s):
    scan = scan_bag(spec, topic=topic, odometry_topic=odometry_topic, imu_topic=imu_topic)
    indices = plan_bag_frames(scan, selection, max_offset_s)
    notes = list(scan.notes)
    for what, track in (("odometry", scan.odometry), ("attitude", scan.attitude)):
        notes.append(f"{what}: " + ("none in the bag" if track is None
                                    else track.describe(scan.origin_ns) + ", matched nearest in time"))
    return scan.kind, (lambda: read_bag_frames(scan, indices, max_offset_s)), notes, scan


def _source_calibration(calibration, scan, size, undistort: bool, notes: list, what: str) -> CameraCalibration | None:
    """The calibration a source uses (given, else a bag's ``camera_info``, else none), noted in `notes`."""
    camera = _as_calibration(calibration)
    if camera is None and scan is not None and scan.calibration is not None:
        camera = scan.calibration
    if camera is None:
        notes.append(PINHOLE_NOTE)
        return None
    notes.append(camera.describe() + (", images undistorted" if undistort and camera.has_distortion else ""))
    if size is not None:
        camera.check_image_shape(size, what)
    return camera


def open_source(
    spec: str | Path | Sequence[str | Path],
    *,
    selection: FrameSelection | None = None,
    topic: str | None = None,
    calibration: str | Path | CameraCalibration | None = None,
    undistort: bool = True,
    odometry_topic: str | None = None,
    imu_topic: str | None = None,
    max_offset_s: float = MAX_MATCH_OFFSET_S,
) -> FrameSource:
    """Open images, a folder, a glob, a video or a ROS bag as a lazy source of frames.

    What `spec` is decides the kind: several paths are image files; one path
    is a glob (``frames/*.png``), a folder of images, a video (by its ending:
    :data:`~gapflyt.sources.video.VIDEO_SUFFIXES`), a bag (``.bag``, ``.db3``,
    ``.mcap``, or a folder holding ``metadata.yaml``) or one image file.

    Parameters
    ----------
    spec : str, Path or sequence of them
    selection : FrameSelection, optional
        Default: every frame.
    topic : str, optional
        Image topic of a bag; needed when it has several.
    calibration : path or CameraCalibration, optional
        Default: a bag's ``camera_info`` if it has one, else none (an ideal
        pinhole, said in the notes).
    undistort : bool
        Undistort the images with the calibration before yielding them.
    odometry_topic, imu_topic : str, optional
        Bag topics of the pose and attitude; default: the first of each type.
    max_offset_s : float
        Largest time offset at which a bag's odometry or IMU sample is matched
        to an image, seconds (> 0).

    Returns
    -------
    FrameSource

    Raises
    ------
    InvalidInputError
        Everything that can be checked before reading pixels: missing files,
        an unreadable video or bag, no or ambiguous image topic, unknown
        encodings, a selection past the end, odometry that does not overlap
        the images, a calibration of another image size. Problems found
        while reading (a corrupt image) are raised when that frame is reached.
    """
    selection = FrameSelection() if selection is None else selection
    if not isinstance(selection, FrameSelection):
        raise InvalidInputError(f"selection must be a FrameSelection, got {type(selection).__name__}")
    check_real(max_offset_s, "max_offset_s", 0.0, low_open=True)
    specs = [spec] if isinstance(spec, (str, Path)) else list(spec)
    if not specs:
        raise InvalidInputError("no source given")
    single = Path(specs[0]) if len(specs) == 1 else None
    scan = None
    size = None
    if single is None or is_glob(str(single)) or (single.is_dir() and not is_bag(single)):
        others = [s for s in specs if Path(s).suffix.lower() in VIDEO_SUFFIXES or is_bag(s)]
        if single is None and others:
            raise InvalidInputError(f"give one video or one bag at a time, not a list with {others[0]}")
        kind, read, notes, _ = _open_images(specs if single is None else single, selection)
    elif single.suffix.lower() in VIDEO_SUFFIXES:
        kind, read, notes, size = _open_video(single, selection)
    elif is_bag(single):
        kind, read, notes, scan = _open_bag(single, selection, topic, odometry_topic, imu_topic, max_offset_s)
        size = scan.image_shape
    else:
        kind, read, notes, _ = _open_images([single], selection)
    if topic is not None and scan is None:
        raise InvalidInputError(f"topic={topic!r} applies to bags only, but {specs[0]} is {kind}")
    camera = _source_calibration(calibration, scan, size, undistort, notes, f"the frames of {specs[0]}")
    return FrameSource(str(specs[0]) if len(specs) == 1 else f"{len(specs)} images", kind, read,
                       selection, camera, undistort, notes)
