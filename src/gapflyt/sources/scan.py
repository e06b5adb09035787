"""A TS²P scan taken from a recording: reference, scan frames, recorded attitude and camera poses.

A recorded flight gives, besides the images, the vehicle's own estimate of
its pose (``Frame.odometry``) and attitude (``Frame.attitude``, from an IMU).
The simulated mission derotates its scan with the IMU and measures the gap
with the odometry's translations (:mod:`gapflyt.mission.scan_detection`);
:func:`recorded_scan` prepares a recording the same way:

- the scan frames are warped to the reference frame's attitude
  (:func:`gapflyt.geometry.derotation.derotate`), so that the flow is the
  translation-only flow TS²P assumes (paper Sec. III-A, Ω ≈ 0);
- the camera poses come from the recorded body poses through the camera
  mount, for the metric size (:mod:`gapflyt.perception.gapsize`).

The recorded poses are those of the body (ROS ``base_link``: x forward, y
left, z up); the camera is taken as mounted like the project's vehicle
(:class:`~gapflyt.vehicle.camera_mount.CameraMount`: looking ahead, tilted
up by `uptilt_deg`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from gapflyt._shared.validation import check_instance, check_integer, check_real
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, Pose
from gapflyt.geometry.derotation import derotate
from gapflyt.sources.frame import Frame, PoseEstimate
from gapflyt.vehicle.camera_mount import DEFAULT_CAMERA_UPTILT_DEG, CameraMount, camera_rotation

__all__ = ["RecordedScan", "recorded_scan", "derotate_frame", "frame_attitude", "check_frame_sizes"]


@dataclass(frozen=True, eq=False)
class RecordedScan:
    """The frames of one scan, ready for :func:`~gapflyt.perception.detect.detect_gap`.

    Attributes
    ----------
    reference : Frame
        The frame in which the gap is detected.
    scan : tuple of Frame
        The other frames; their images are derotated to the reference's
        attitude when :attr:`derotated`.
    camera : PinholeCamera
        Intrinsics of the images (calibrated, or the assumed pinhole).
    mount : CameraMount
        Camera on the body, turning recorded body poses into camera poses.
    derotated : bool
        Whether every frame had a recorded attitude and the scan was derotated.
    reference_rotation : ndarray, shape (3, 3), or None
        Camera-to-world rotation of the reference from its recorded attitude,
        when :attr:`derotated`.
    reference_pose : Pose or None
        Camera pose of the reference from the odometry; None without odometry.
    scan_poses : tuple of Pose, or None
        Camera poses of :attr:`scan` from the odometry, likewise.
    largest_offset_s : float or None
        Largest time offset between an image and the odometry or attitude
        matched to it, seconds; None when nothing was matched.
    notes : tuple of str
        What was used and what was missing, in words.
    """

    reference: Frame
    scan: tuple[Frame, ...]
    camera: PinholeCamera
    mount: CameraMount
    derotated: bool
    reference_rotation: np.ndarray | None
    reference_pose: Pose | None
    scan_poses: tuple[Pose, ...] | None
    largest_offset_s: float | None
    notes: tuple[str, ...]

    @property
    def has_odometry(self) -> bool:
        """Whether camera poses (hence the metric size) are known."""
        return self.scan_poses is not None

    @property
    def scan_images(self) -> list[np.ndarray]:
        return [f.image for f in self.scan]


def check_frame_sizes(frames: Sequence[Frame]) -> None:
    """Raise :class:`InvalidInputError` naming every frame's size unless all frames have one size."""
    if len({f.shape for f in frames}) > 1:
        sizes = ", ".join(f"{f.name or f.index}: {f.shape[0]}x{f.shape[1]}" for f in frames)
        raise InvalidInputError(f"frame sizes differ ({sizes})")


def frame_attitude(frame: Frame) -> PoseEstimate | None:
    """The recorded attitude of `frame`: the IMU's if matched, else the odometry's, else None."""
    return frame.attitude if frame.attitude is not None else frame.odometry


def _largest_offset(frames: Sequence[Frame]) -> float | None:
    offsets = [abs(e.offset_s) for f in frames for e in (f.odometry, f.attitude) if e is not None]
    return max(offsets) if offsets else None


def _missing(frames: Sequence[Frame], has) -> str:
    names = [f.name or str(f.index) for f in frames if not has(f)]
    return ", ".join(names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")


def recorded_scan(frames: Sequence[Frame], camera: PinholeCamera, *, ref_index: int = 0,
                  uptilt_deg: float = DEFAULT_CAMERA_UPTILT_DEG) -> RecordedScan:
    """Split recorded frames into reference and scan; derotate and pose them from the recording.

    Parameters
    ----------
    frames : sequence of Frame
        The selected frames of a source, at least two, all of one size.
    camera : PinholeCamera
        Intrinsics of the (undistorted) images; its size must be theirs.
    ref_index : int
        Position of the reference among `frames` (0-based); the others, in
        order, are the scan frames.
    uptilt_deg : float
        Upward tilt of the camera's optical axis from the body's x-y plane,
        degrees, in [-90, 90].

    Returns
    -------
    RecordedScan
        Derotated when every frame has a recorded attitude; with camera poses
        when every frame has a recorded position. A partial recording is used
        for neither, and :attr:`RecordedScan.notes` says which frames lack it.

    Raises
    ------
    InvalidInputError
        Fewer than two frames, `ref_index` out of range, frames of different
        sizes, or a camera of another size.
    """
    frames = list(frames)
    if len(frames) < 2:
        raise InvalidInputError(
            f"fewer than two images: a scan needs the reference frame and at least one more, got {len(frames)}")
    check_instance(camera, "camera", PinholeCamera)
    ref_index = check_integer(ref_index, "ref_index", 0)
    if ref_index >= len(frames):
        raise InvalidInputError(
            f"the reference index {ref_index} is past the {len(frames)} selected frames (0..{len(frames) - 1})")
    check_frame_sizes(frames)
    if frames[0].shape != (camera.height, camera.width):
        raise InvalidInputError(f"the camera is {camera.width}x{camera.height} px but the frames are "
                                f"{frames[0].shape[1]}x{frames[0].shape[0]} (width x height)")
    mount = CameraMount(camera=camera,
                        rotation_body_camera=camera_rotation(check_real(uptilt_deg, "uptilt_deg", -90.0, 90.0)))
    reference = frames[ref_index]
    scan = [f for i, f in enumerate(frames) if i != ref_index]
    notes = []
    derotated = all(frame_attitude(f) is not None for f in frames)
    ref_rotation = None
    if derotated:
        ref_rotation = _camera_rotation(reference, mount)
        scan = [_derotated(f, mount, ref_rotation) for f in scan]
        notes.append("scan frames derotated to the reference's recorded attitude "
                     f"(camera tilted up {uptilt_deg:g} deg on the body)")
    elif any(frame_attitude(f) is not None for f in frames):
        notes.append("scan not derotated: no recorded attitude for frames "
                     + _missing(frames, lambda f: frame_attitude(f) is not None))
    else:
        notes.append("scan not derotated: the source has no recorded attitude (the scan is taken as rotation-free)")
    with_position = all(f.odometry is not None and f.odometry.position is not None for f in frames)
    reference_pose, scan_poses = None, None
    if with_position:
        reference_pose = mount.pose(reference.odometry.position, reference.odometry.rotation)
        scan_poses = tuple(mount.pose(f.odometry.position, f.odometry.rotation) for f in scan)
    else:
        notes.append("no metric size: " + (
            "the source has no recorded odometry" if not any(f.odometry is not None for f in frames)
            else "no recorded position for frames "
            + _missing(frames, lambda f: f.odometry is not None and f.odometry.position is not None)))
    return RecordedScan(reference=reference, scan=tuple(scan), camera=camera, mount=mount, derotated=derotated,
                        reference_rotation=ref_rotation, reference_pose=reference_pose, scan_poses=scan_poses,
                        largest_offset_s=_largest_offset(frames), notes=tuple(notes))


def _camera_rotation(frame: Frame, mount: CameraMount) -> np.ndarray:
    return mount.pose(np.zeros(3), frame_attitude(frame).rotation).rotation


def _derotated(frame: Frame, mount: CameraMount, reference_rotation: np.ndarray) -> Frame:
    image = derotate(frame.image, mount.camera, _camera_rotation(frame, mount), reference_rotation)[0]
    return replace(frame, image=image)


def derotate_frame(frame: Frame, scan: RecordedScan) -> tuple[Frame, bool]:
    """`frame` warped to the attitude of the scan's reference, as the scan frames were.

    Parameters
    ----------
    frame : Frame
        A later frame of the same recording (tracking), of the scan's size.
    scan : RecordedScan

    Returns
    -------
    frame : Frame
        Derotated when the scan was and `frame` has a recorded attitude, else `frame` itself.
    derotated : bool
    """
    if not scan.derotated or frame_attitude(frame) is None:
        return frame, False
    return _derotated(frame, scan.mount, scan.reference_rotation), True
