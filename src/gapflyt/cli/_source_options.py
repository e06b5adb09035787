"""The frame-source options that ``gapflyt detect`` and ``gapflyt track`` share, and their reading.

``SOURCE [SOURCE ...]`` is image files, a folder, a glob, a video or a bag
(:func:`gapflyt.sources.open_source`); ``--start``/``--start-time``,
``--frames`` and ``--step`` select frames, ``--topic`` picks a bag's image
topic and ``--camera`` gives the calibration. What the source said, chose or
assumed goes to standard error as ``note:`` lines and into the JSON outputs.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape

from gapflyt.cli._common import err_console, exit_status_on_error, fail

__all__ = [
    "SourcesArgument", "StartOption", "StartTimeOption", "StepOption", "TopicOption", "CameraOption",
    "RefIndexOption", "HfovOption", "UptiltOption", "OpenedSource", "open_frames", "camera_for", "camera_record",
    "print_notes", "parse_vehicle_size",
]

SourcesArgument = Annotated[Optional[list[str]], typer.Argument(
    help="Image files, a folder, a glob (quoted: 'frames/*.png'), a video (.mp4/.avi/.mkv) or a ROS bag "
         "(.bag, .db3, .mcap, a ROS 2 bag folder).", show_default=False)]
StartOption = Annotated[Optional[int], typer.Option(
    help="Index of the first frame to read (0-based). Exclusive with --start-time.", show_default=False)]
StartTimeOption = Annotated[Optional[float], typer.Option(
    "--start-time", help="Time of the first frame to read, s (videos and bags).", show_default=False)]
StepOption = Annotated[int, typer.Option(help="Read every M-th frame from the first one.")]
TopicOption = Annotated[Optional[str], typer.Option(
    help="Image topic of a bag (needed when it has several).", show_default=False)]
CameraOption = Annotated[Optional[Path], typer.Option(
    "--camera", help="Camera calibration: a ROS camera_info YAML, or an OpenCV YAML/JSON. Default: a bag's "
                     "camera_info, else an ideal pinhole (--hfov).", show_default=False)]
RefIndexOption = Annotated[int, typer.Option(
    help="Position of the reference frame among the selected frames (0: the first).")]
HfovOption = Annotated[Optional[float], typer.Option(
    help="Horizontal field of view of the ideal pinhole assumed without --camera, degrees "
         "(default: the project's camera, 70).", show_default=False)]
UptiltOption = Annotated[float, typer.Option(
    help="Upward tilt of the camera on the body, degrees: turns the recorded body poses into camera poses.")]

_SIZE = re.compile(r"^\s*([0-9]*\.?[0-9]+)\s*[x×X*]\s*([0-9]*\.?[0-9]+)\s*$")


@dataclass
class OpenedSource:
    """An opened frame source and the intrinsics of its images.

    Attributes
    ----------
    source : gapflyt.sources.FrameSource
    camera : PinholeCamera
        Calibrated intrinsics, else the ideal pinhole assumed.
    assumed_hfov_deg : float or None
        The assumed pinhole's field of view; None with a calibration.
    notes : list of str
    """

    source: object
    camera: object
    assumed_hfov_deg: float | None
    notes: list


def _selection(start, start_time, frames, step):
    from gapflyt.sources import FrameSelection

    return FrameSelection(start=start, start_time_s=start_time, frames=frames, step=step)


def _is_recording(sources: list[str]) -> bool:
    from gapflyt.sources import is_bag
    from gapflyt.sources.video import VIDEO_SUFFIXES

    return len(sources) == 1 and (Path(sources[0]).suffix.lower() in VIDEO_SUFFIXES or is_bag(sources[0]))


def open_frames(sources: list[str] | None, *, start=None, start_time=None, frames=None, step=1, topic=None,
                camera: Path | None = None, hfov=None, default_frames: int | None = None):
    """Open the SOURCE arguments; exit 2 with a message on bad input.

    Parameters
    ----------
    sources : list of str
    start, start_time, frames, step, topic, camera
        The CLI options (see :func:`gapflyt.sources.open_source`).
    hfov : float, optional
        Field of view of the assumed pinhole, degrees; refused with a calibration.
    default_frames : int, optional
        Frames read from a video or bag when ``--frames`` is not given (a
        recording is rarely meant whole); None reads to the end.

    Returns
    -------
    OpenedSource
        Its ``camera`` is set by :func:`camera_for` once the frame size is known.
    """
    from gapflyt.sources import open_source

    if not sources:
        fail("no SOURCE given: give image files, a folder, a glob, a video or a bag")
    spec = sources[0] if len(sources) == 1 else sources
    if hfov is not None and camera is not None:
        fail("--hfov describes the assumed pinhole; with --camera the calibration gives the intrinsics")

    notes = []
    if frames is None and default_frames is not None and _is_recording(sources):
        frames = default_frames
        notes.append(f"the first {default_frames} selected frames of the recording are read (--frames)")
    with exit_status_on_error():
        source = open_source(spec, selection=_selection(start, start_time, frames, step), topic=topic,
                             calibration=camera)
    return OpenedSource(source, None, hfov, [*source.notes, *notes])


def camera_for(opened: OpenedSource, width: int, height: int) -> None:
    """Set ``opened.camera`` for images of `width` x `height`: the calibration's, else the assumed pinhole."""
    from gapflyt.constants import CAMERA_HFOV_DEG
    from gapflyt.geometry.camera import PinholeCamera
    from gapflyt.sources.source import PINHOLE_NOTE

    with exit_status_on_error():
        if opened.source.camera is not None:
            opened.camera = opened.source.pinhole_camera(width, height)
            opened.assumed_hfov_deg = None
            return
        hfov = CAMERA_HFOV_DEG if opened.assumed_hfov_deg is None else opened.assumed_hfov_deg
        opened.camera = PinholeCamera.from_hfov(width, height, hfov)
        opened.assumed_hfov_deg = hfov
    opened.notes = [n for n in opened.notes if n != PINHOLE_NOTE]
    opened.notes.append(f"no camera calibration: an ideal pinhole without distortion is assumed, "
                        f"{hfov:g} deg horizontal field of view (fx = fy = {opened.camera.fx:.1f} px)")


def camera_record(opened: OpenedSource) -> dict:
    """The intrinsics in use, for the JSON outputs."""
    cam = opened.camera
    return {"calibrated": opened.assumed_hfov_deg is None, "assumed_pinhole_hfov_deg": opened.assumed_hfov_deg,
            "undistorted": bool(opened.source.undistorted), "width": cam.width, "height": cam.height,
            "fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy}


def print_notes(notes) -> None:
    """Each note as a ``note:`` line on standard error."""
    for note in notes:
        err_console.print(escape(f"note: {note}"), highlight=False)


def parse_vehicle_size(text: str | None):
    """``--vehicle-size W×H`` (metres) as a ClearanceEllipsoid; default the Bebop 2's."""
    from gapflyt.vehicle.airframe import BEBOP2_TX2_BODY, BEBOP2_TX2_DIMENSIONS_M
    from gapflyt.vehicle.body import ClearanceEllipsoid

    if text is None:
        return BEBOP2_TX2_BODY, "Bebop 2"
    match = _SIZE.match(text)
    if not match or min(float(match[1]), float(match[2])) <= 0:
        fail(f"--vehicle-size must be WIDTHxHEIGHT in metres, both > 0 (e.g. 0.38x0.12), got {text!r}")
    width, height = float(match[1]), float(match[2])
    # Only the section through the wall (width x height) matters for the fit; the length is the Bebop's.
    return ClearanceEllipsoid.from_dimensions(BEBOP2_TX2_DIMENSIONS_M[0], width, height), f"{width:g}x{height:g} m"
