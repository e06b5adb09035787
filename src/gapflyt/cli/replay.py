"""``gapflyt replay``: the mission's perception chain, offline, over a recorded flight.

The bag's odometry and frames go, in time order, into the same onboard
mission a flight runs (:func:`gapflyt.sim.replay.replay_recording`); the
outputs are a per-frame CSV (time, phase, detection, safe point, servo
command), the command of every tick, an overlay video and a JSON summary.
A bag from ``gapflyt fly --record`` replays to the flight's own outputs,
bit for bit.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer
from rich.markup import escape
from rich.table import Table

from gapflyt._shared.formatting import format_number
from gapflyt._shared.jsonio import write_json
from gapflyt._shared.outputs import remove_stale
from gapflyt.cli._common import (
    check_output_folder_option,
    console,
    exit_status_on_error,
    fail,
    output_folder,
    write_outputs,
)
from gapflyt.cli._rerun_option import RerunOption, rerun_log
from gapflyt.cli._source_options import CameraOption, StartOption, StartTimeOption, StepOption, TopicOption, print_notes

__all__ = ["replay"]

#: The outputs in --out.
FRAMES_CSV, COMMANDS_CSV, VIDEO, SUMMARY = "frames.csv", "commands.csv", "replay.mp4", "replay.json"


class _OverlayVideo:
    """The overlay video, written frame by frame (memory stays one frame) and renamed when complete."""

    def __init__(self, path: Path, fps: float):
        import imageio.v3 as iio

        self.path = path
        self._staging = path.parent / f".{path.name}.partial-{os.getpid()}.mp4"
        self._file = iio.imopen(self._staging, "w", plugin="pyav")
        self._file.init_video_stream("libx264", fps=fps)
        self.frames = 0

    def write(self, image: np.ndarray) -> None:
        h, w = image.shape[:2]
        # H.264 in yuv420p needs even sides.
        self._file.write_frame(np.ascontiguousarray(image[: h - h % 2, : w - w % 2]))
        self.frames += 1

    def close(self, keep: bool) -> None:
        self._file.close()
        if keep and self.frames:
            os.replace(self._staging, self.path)
        else:
            self._staging.unlink(missing_ok=True)


def replay(
    source: Annotated[Path, typer.Argument(
        help="A recorded flight: a ROS 2 bag folder (or its .mcap/.db3) or a ROS 1 .bag, with images and "
             "odometry (gapflyt fly --record writes one).", show_default=False)],
    out: Annotated[Path, typer.Option(help="Folder for frames.csv, commands.csv, replay.mp4 and replay.json.")] = Path(
        "gapflyt-replay"),
    start: StartOption = None,
    start_time: StartTimeOption = None,
    frames: Annotated[Optional[int], typer.Option(
        help="Number of frames to replay; the replay ends at the last one (default: to the end).",
        show_default=False)] = None,
    step: StepOption = 1,
    topic: TopicOption = None,
    odometry_topic: Annotated[Optional[str], typer.Option(
        help="Odometry topic (nav_msgs/Odometry or PoseStamped) when the bag has several.", show_default=False)] = None,
    camera: CameraOption = None,
    video: Annotated[bool, typer.Option(help="Write the overlay video replay.mp4.")] = True,
    rerun: RerunOption = None,
) -> None:
    """Replay a recorded flight through the onboard mission: scan, detect, track, safe point, servo commands.

    Nothing is sent to any vehicle. Exit status 0 when the replay ran, 2 on bad
    input (a bag without images or odometry, a bad selection or calibration).
    """
    from gapflyt.sim.replay import open_recording
    from gapflyt.sources import FrameSelection, load_calibration

    check_output_folder_option(out, "--out")
    log = rerun_log(rerun, "gapflyt-replay")
    with exit_status_on_error():
        selection = FrameSelection(start=start, start_time_s=start_time, frames=frames, step=step)
        calibration = None if camera is None else load_calibration(camera)
        recording = open_recording(source, topic=topic, odometry_topic=odometry_topic, calibration=calibration)
        if calibration is not None and recording.document is None and recording.scan.image_shape is not None:
            calibration.check_image_shape(recording.scan.image_shape, "the bag's images")
    print_notes(recording.notes)
    output_folder(out)
    result = _run(recording, selection, calibration if recording.document is None else None, out, video, log)
    _write_outputs(result, recording, out)
    _print_replay(result, recording, out, video)


def _run(recording, selection, calibration, out: Path, video: bool, log):
    """Replay with the overlay video and the rerun log fed frame by frame."""
    from gapflyt.mission.status import MissionPhase
    from gapflyt.sim.replay import replay_recording
    from gapflyt.viz.flight import draw_overlay
    from gapflyt.viz.rerun import MissionFrameLog

    writer = _OverlayVideo(out / VIDEO, recording.mount.frame_rate_hz) if video else None
    if writer is None:
        remove_stale(out / VIDEO)
    ok = False

    mission_log = None if log is None else MissionFrameLog(log)

    def on_frame(mission, output, frame, estimate):
        if writer is not None and mission.frames:
            writer.write(draw_overlay(mission.frames[-1]))
        if mission_log is not None:
            mission_log(mission, output, frame, estimate)

    try:
        if log is not None:
            log.__enter__()
            _log_world(log, recording)
        with exit_status_on_error("replay failed: "):
            result = replay_recording(recording, selection=selection, calibration=calibration, on_frame=on_frame)
        if log is not None:
            log.trajectory([t for t, _ in result.commands], result.positions)
            log.commands(result.commands)
        ok = True
    finally:
        if writer is not None:
            writer.close(keep=ok)
        if log is not None:
            log.__exit__(None if ok else RuntimeError, None, None)
    if not result.outputs:
        fail("the mission took no frame from the recording: nothing to replay "
             f"(its phases: {', '.join(p.value for _, p in result.phase_times) or MissionPhase.HOVER.value})")
    return result


def _log_world(log, recording) -> None:
    """The walls and the gap of a simulated flight, from its recording."""
    if recording.document is None or "flight" not in recording.document:
        return
    from gapflyt.sim.scene import Scene

    with exit_status_on_error():
        log.scene(Scene.from_dict(recording.document["flight"]["scene"]))


def _summary(result, recording) -> dict:
    detections = [o for o in result.outputs if o.detection_frame is not None]
    last = detections[-1] if detections else None
    return {
        "status": None if result.status is None else result.status.name,
        "frames": len(result.outputs), "ticks": len(result.commands), "skipped_frames": result.skipped_frames,
        "detections": len(detections),
        "gap_size_m": None if last is None or last.gap_size_m is None else list(last.gap_size_m),
        "phases": [[t, p.value] for t, p in result.phase_times],
        "duration_s": result.duration_s, "wall_s": result.wall_s, "realtime_factor": result.realtime_factor,
        "simulated_flight": recording.document is not None, "notes": recording.notes,
    }


def _write_outputs(result, recording, out: Path) -> None:
    from gapflyt.sim.flightlog import command_csv, frame_csv

    write_outputs([(out / FRAMES_CSV, lambda: frame_csv(result.outputs).encode()),
                   (out / COMMANDS_CSV, lambda: command_csv(result.commands).encode())])
    write_json(out / SUMMARY, _summary(result, recording))


def _print_replay(result, recording, out: Path, video: bool) -> None:
    s = _summary(result, recording)
    table = Table(title=escape(f"replay of {recording.scan.spec}"))
    table.add_column("")
    table.add_column("")
    rows = [
        ("frames / ticks", f"{s['frames']} / {s['ticks']} ({s['skipped_frames']} frames not wanted)"),
        ("phases", " → ".join(p for _, p in s["phases"])),
        ("detections", str(s["detections"])),
        ("gap size (w × h)", format_number(None if s["gap_size_m"] is None else s["gap_size_m"][:2], 3, " m")),
        ("mission ended", s["status"] or "no (the recording ended first)"),
        ("recorded time", format_number(s["duration_s"], 2, " s")),
        ("replay speed", f"{format_number(s['realtime_factor'], 2, '×')} real time ({s['wall_s']:.2f} s)"),
    ]
    for k, v in rows:
        table.add_row(k, escape(v))
    console.print(table)
    console.print(escape(f"wrote {out / FRAMES_CSV}, {out / COMMANDS_CSV}, {out / SUMMARY}"
                         + (f", {out / VIDEO}" if video else "")), highlight=False)
