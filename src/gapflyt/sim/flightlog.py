"""What the mission made of each frame, logged the same way in a flight and in its replay.

:func:`deliver_frame` hands a frame to the mission and returns a
:class:`FrameOutput`: the phase, a detection accepted at that frame, the
tracked safe point and the command. The harness
(:func:`gapflyt.sim.harness.simulate_mission`) and the replay
(:func:`gapflyt.sim.replay.replay_recording`) both deliver frames through
it and write the same CSV (:func:`frame_csv`), so "the replay reproduces
the flight" is a comparison of two files. Numbers are written with
``repr``, which round-trips a float exactly.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass

import numpy as np

from gapflyt.mission.state_machine import GapFlytMission
from gapflyt.vehicle.camera_mount import CameraFrame
from gapflyt.vehicle.state import VehicleState

__all__ = ["FRAME_COLUMNS", "COMMAND_COLUMNS", "FrameOutput", "deliver_frame", "command_values", "frame_csv",
           "command_csv"]

#: The command's columns: cmd_vel's world velocity (m/s), cmd_ctatt's thrust (N) and attitude quaternion.
COMMAND_COLUMNS = ("cmd_vx_mps", "cmd_vy_mps", "cmd_vz_mps", "cmd_thrust_n", "cmd_qx", "cmd_qy", "cmd_qz", "cmd_qw")

#: Columns of the per-frame CSV.
FRAME_COLUMNS = (
    "time_s", "frame", "phase", "detection_frame", "opening_area_px", "gap_width_m", "gap_height_m", "wall_depth_m",
    "safe_x_px", "safe_y_px", "body_x_px", "body_y_px", *COMMAND_COLUMNS,
)


def command_values(command: dict | None) -> tuple:
    """The command as the values of :data:`COMMAND_COLUMNS` (None where the control abstraction has none)."""
    values = [None] * len(COMMAND_COLUMNS)
    if command is None:
        return tuple(values)
    if "cmd_v" in command:
        values[0:3] = (float(v) for v in np.asarray(command["cmd_v"], dtype=float))
    if "cmd_thrust" in command:
        values[3] = float(command["cmd_thrust"])
    if "cmd_q" in command:
        values[4:8] = (float(v) for v in np.asarray(command["cmd_q"], dtype=float))
    return tuple(values)


@dataclass(frozen=True)
class FrameOutput:
    """The mission's outputs after one delivered frame.

    Attributes
    ----------
    time_s : float
        Time of the estimate the frame came with, seconds.
    frame_index : int or None
        The frame's index; None when none could be taken (``on_frame(None, ...)``).
    phase : str
        Phase after the frame (its value, e.g. ``"align"``).
    detection_frame : int or None
        Reference frame of a detection accepted at this frame.
    opening_area_px : int or None
        Its opening's area, pixels.
    gap_size_m : (float, float, float) or None
        Its metric width, height and wall depth, metres.
    safe_point_px, body_point_px : (float, float) or None
        The tracked safe point and the body centre's projection, raw-frame pixels.
    command : tuple
        :func:`command_values` of the command after the frame.
    """

    time_s: float
    frame_index: int | None
    phase: str
    detection_frame: int | None
    opening_area_px: int | None
    gap_size_m: tuple | None
    safe_point_px: tuple | None
    body_point_px: tuple | None
    command: tuple

    def row(self) -> tuple:
        """The values of :data:`FRAME_COLUMNS`."""
        gap = self.gap_size_m or (None, None, None)
        safe = self.safe_point_px or (None, None)
        body = self.body_point_px or (None, None)
        return (self.time_s, self.frame_index, self.phase, self.detection_frame, self.opening_area_px, *gap,
                *safe, *body, *self.command)


def _pair(point) -> tuple | None:
    return None if point is None else (float(point[0]), float(point[1]))


def deliver_frame(mission: GapFlytMission, frame: CameraFrame | None, estimate: VehicleState) -> FrameOutput:
    """``mission.on_frame(frame, estimate)``, and what came of it.

    The safe point needs the mission's frame records (``record_frames=True``);
    without them the point columns stay empty.
    """
    detections, records = len(mission.detections), len(mission.frames)
    mission.on_frame(frame, estimate)
    detection = mission.detections[-1] if len(mission.detections) > detections else None
    record = mission.frames[-1] if len(mission.frames) > records else None
    gap = None
    if detection is not None and detection.gap_size is not None:
        size = detection.gap_size
        gap = (float(size.width_m), float(size.height_m), float(size.depth_m))
    return FrameOutput(
        time_s=float(estimate.time_s), frame_index=None if frame is None else int(frame.index),
        phase=mission.phase.value,
        detection_frame=None if detection is None else int(detection.frame_index),
        opening_area_px=None if detection is None else int(np.count_nonzero(detection.opening)),
        gap_size_m=gap,
        safe_point_px=None if record is None else _pair(record.safe_point_px),
        body_point_px=None if record is None else _pair(record.body_point_px),
        command=command_values(mission.command),
    )


def _cell(value) -> str:
    if value is None:
        return ""
    return repr(value) if isinstance(value, float) else str(value)


def _csv(columns, rows) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_cell(v) for v in row])
    return buffer.getvalue()


def frame_csv(outputs) -> str:
    """CSV text of :class:`FrameOutput` s, one line each (floats exact)."""
    return _csv(FRAME_COLUMNS, (o.row() for o in outputs))


def command_csv(commands) -> str:
    """CSV text of ``(time_s, command_values)`` pairs: the command sent at each control tick."""
    return _csv(("time_s", *COMMAND_COLUMNS), ((t, *values) for t, values in commands))
