"""Replaying a recorded flight through the onboard mission: the harness's counterpart for recorded data.

:func:`replay_recording` feeds the odometry and the frames of a bag, in
time order, into the same :class:`~gapflyt.mission.GapFlytMission` a flight
runs (scan → detect → track → safe point → servo command), with nothing
sent anywhere: it shows what the flight code would have done with that data.

Each odometry message is one control tick (``mission.update``); a frame is
handed over (:func:`gapflyt.sim.flightlog.deliver_frame`) with the latest
estimate at or before its stamp, when the mission wants one; the command
in force after the tick is logged. A bag that ``gapflyt fly --record``
wrote (:mod:`gapflyt.sim.recording`) carries its mission config, camera
mount and missed frames, so its replay gives the flight's per-frame outputs
and commands bit for bit. Any other bag with images and
``nav_msgs/Odometry`` (or ``PoseStamped``) replays with the default mission
config, its ``camera_info`` (or ``calibration``) and a simulated Bebop 2 as
the vehicle model (its mass and the speed-up distances of its autopilot).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, fields

import numpy as np

from gapflyt.control.visual_servo import make_visual_servo
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera
from gapflyt.mission.config import MissionConfig
from gapflyt.mission.state_machine import GapFlytMission
from gapflyt.perception.params import DetectionParams
from gapflyt.sim.dynamics import Quadrotor, QuadrotorInterface
from gapflyt.sim.flightlog import FrameOutput, command_values, deliver_frame
from gapflyt.sim.odometry import NS_PER_S
from gapflyt.sim.recording import MISSED_FRAME_EVENT, RECORDING_FORMAT, TOPICS
from gapflyt.sim.settings import SimulationSettings
from gapflyt.sources.bagread import BagScan, open_bag, plan_bag_frames, read_bag_frames, scan_bag
from gapflyt.sources.calibration import CameraCalibration
from gapflyt.sources.selection import FrameSelection
from gapflyt.vehicle.camera_mount import CameraFrame, CameraMount
from gapflyt.vehicle.state import VehicleState

__all__ = ["Recording", "ReplayResult", "open_recording", "replay_recording", "mission_config_from_dict"]


def mission_config_from_dict(data: dict) -> MissionConfig:
    """Inverse of ``dataclasses.asdict(MissionConfig)`` (JSON lists back to tuples)."""
    try:
        detection = {k: tuple(v) if isinstance(v, list) else v for k, v in data["detection"].items()}
        values = {f.name: data[f.name] for f in fields(MissionConfig) if f.name != "detection"}
        return MissionConfig(**values, detection=DetectionParams(**detection))
    except (KeyError, TypeError) as exc:
        raise InvalidInputError(f"the recording's mission config is incomplete or unknown: {exc}") from exc


def _mount_from_dict(data: dict) -> CameraMount:
    try:
        return CameraMount(PinholeCamera.from_dict(data["camera"]), np.array(data["position_body_m"]),
                           np.array(data["rotation_body_camera"]), float(data["frame_rate_hz"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise InvalidInputError(f"the recording's camera mount is incomplete: {exc}") from exc


def _read_strings(spec, topics: tuple[str, ...]) -> dict[str, list[tuple[int, str]]]:
    """The ``std_msgs/String`` messages of `topics` that the bag has: (stamp ns, text) in bag order."""
    found: dict[str, list[tuple[int, str]]] = {t: [] for t in topics}
    with open_bag(spec) as reader:
        conns = [c for c in reader.connections if c.topic in found and c.msgtype == "std_msgs/msg/String"]
        # No connection given reads every message: only ask when there are some.
        for conn, logtime, raw in reader.messages(connections=conns) if conns else ():
            found[conn.topic].append((int(logtime), str(reader.deserialize(raw, conn).data)))
    return found


@dataclass(frozen=True, eq=False)
class Recording:
    """A bag opened for replay: its first pass, the mission's setup and the missed frames.

    Attributes
    ----------
    scan : BagScan
        Image stamps, the odometry track and the calibration.
    config : MissionConfig
    mount : CameraMount
    record_frames : bool
        Whether the flight kept frame records (the replay does the same, so
        that the mission asks for the same frames).
    missed_ns : ndarray of int64
        Stamps of frames that were due but could not be taken.
    document : dict or None
        The ``/gapflyt/recording`` document of a simulated flight.
    notes : list of str
    """

    scan: BagScan
    config: MissionConfig
    mount: CameraMount
    record_frames: bool
    missed_ns: np.ndarray
    document: dict | None
    notes: list = field(default_factory=list)

    @property
    def simulation(self) -> SimulationSettings:
        """The simulated vehicle's settings of a simulated flight (the defaults for any other bag).

        The replay's vehicle model answers the flight code's questions (speed-up
        distances) at the recorded physics rate, as in the flight.
        """
        settings = (self.document or {}).get("simulation")
        if not isinstance(settings, dict):
            return SimulationSettings()
        try:
            return SimulationSettings(**settings)
        except TypeError as exc:
            raise InvalidInputError(f"the recording's simulation settings are unknown: {exc}") from exc

    @property
    def duration_s(self) -> float:
        """Time span of the odometry, seconds."""
        stamps = self.scan.odometry.stamps_ns
        return float(stamps[-1] - stamps[0]) / NS_PER_S


def _default_mount(scan: BagScan, calibration: CameraCalibration | None, notes: list) -> CameraMount:
    """A forward camera with the bag's intrinsics (or the ideal pinhole) and the image topic's rate."""
    rate = 1.0
    if scan.stamps_ns.size > 1:
        span = float(scan.stamps_ns[-1] - scan.stamps_ns[0]) / NS_PER_S
        rate = (scan.stamps_ns.size - 1) / span if span > 0 else rate
    if calibration is not None:
        camera = calibration.camera
    elif scan.image_shape is not None:
        height, width = scan.image_shape
        camera = PinholeCamera.from_hfov(width, height)
        notes.append(f"no camera_info: assuming an ideal pinhole with the default field of view ({width}×{height})")
    else:
        raise InvalidInputError("the bag has compressed images and no camera_info: give a calibration (--camera)")
    notes.append(f"camera mount: forward, default tilt and position; {rate:.1f} Hz from the image stamps")
    return CameraMount(camera=camera, frame_rate_hz=rate)


def open_recording(spec, *, topic: str | None = None, odometry_topic: str | None = None,
                   calibration: CameraCalibration | None = None) -> Recording:
    """Open a bag for :func:`replay_recording`, checking everything a replay needs before it starts.

    Parameters
    ----------
    spec : str or Path
        A ``.bag``, a ROS 2 bag folder or its storage file.
    topic, odometry_topic : str, optional
        Image and odometry topics (default: the recording's, else the only one).
    calibration : CameraCalibration, optional
        Replaces the bag's ``camera_info`` (a recording of a simulated flight keeps its own mount).

    Raises
    ------
    InvalidInputError
        A bag without images or without odometry, an unreadable recording document.
    """
    strings = _read_strings(spec, (TOPICS["recording"], TOPICS["events"]))
    document = None
    if strings[TOPICS["recording"]]:
        document = json.loads(strings[TOPICS["recording"]][0][1])
        if document.get("format") != RECORDING_FORMAT:
            raise InvalidInputError(f"{spec}: recording format {document.get('format')!r}, "
                                    f"this gapflyt reads {RECORDING_FORMAT!r}")
        topic = topic or document["topics"]["image"]
        odometry_topic = odometry_topic or document["topics"]["odometry"]
    scan = scan_bag(spec, topic=topic, odometry_topic=odometry_topic)
    if scan.odometry is None or scan.odometry.positions is None:
        raise InvalidInputError(f"{spec} has no odometry (nav_msgs/Odometry or geometry_msgs/PoseStamped); "
                                "the mission needs a position estimate to replay")
    notes = list(scan.notes) + [scan.odometry.describe(int(scan.odometry.stamps_ns[0]))]
    if document is not None:
        config, mount = mission_config_from_dict(document["mission"]), _mount_from_dict(document["mount"])
        record_frames = bool(document["record_frames"])
        notes.append("mission config and camera mount from the recording (a simulated flight)")
    else:
        config, record_frames = MissionConfig(), True
        mount = _default_mount(scan, calibration or scan.calibration, notes)
        notes.append("mission config: the defaults; vehicle model: the simulated Bebop 2")
    missed = np.array([s for s, text in strings[TOPICS["events"]] if text == MISSED_FRAME_EVENT], dtype=np.int64)
    return Recording(scan=scan, config=config, mount=mount, record_frames=record_frames, missed_ns=missed,
                     document=document, notes=notes)


@dataclass(eq=False)
class ReplayResult:
    """What the mission did over a recording.

    Attributes
    ----------
    outputs : list of FrameOutput
        One per delivered frame, in order.
    commands : list of (float, tuple)
        The command after each tick (time, :func:`~gapflyt.sim.flightlog.command_values`).
    status : ExitStatus or None
        Set when the mission ended itself before the recording did.
    phase_times : list of (float, MissionPhase)
    positions : ndarray, shape (N, 3)
        The odometry positions replayed.
    skipped_frames : int
        Frames the mission did not want when they came.
    duration_s, wall_s : float
        Recorded time replayed and the wall-clock time it took, seconds.
    """

    outputs: list
    commands: list
    status: object
    phase_times: list
    positions: np.ndarray
    skipped_frames: int
    duration_s: float
    wall_s: float

    @property
    def realtime_factor(self) -> float:
        return self.duration_s / self.wall_s if self.wall_s > 0 else float("inf")


def _build_mission(recording: Recording) -> GapFlytMission:
    cfg = recording.config
    # The vehicle model only answers the flight code's questions (mass, body, speed-up distances).
    vehicle = Quadrotor(control_abstraction=cfg.control_abstraction, max_tilt_deg=cfg.max_tilt_deg,
                        physics_rate_hz=recording.simulation.physics_rate_hz)
    controller = make_visual_servo(cfg.control_abstraction, vehicle.mass_kg, cfg.max_tilt_deg)
    return GapFlytMission(cfg, QuadrotorInterface(vehicle), recording.mount, controller,
                          record_frames=recording.record_frames)


def _frames(recording: Recording, indices: list[int], origin_ns: int,
            calibration: CameraCalibration | None) -> Iterator[tuple[int, CameraFrame | None]]:
    """(stamp, frame) of the selected images and the missed frames, in stamp order."""
    missed = iter(sorted(int(s) for s in recording.missed_ns))
    next_missed = next(missed, None)
    for frame in read_bag_frames(recording.scan, indices):
        while next_missed is not None and next_missed < frame.stamp_ns:
            yield next_missed, None
            next_missed = next(missed, None)
        image = frame.image if frame.image.ndim == 3 else np.repeat(frame.image[..., None], 3, axis=2)
        if calibration is not None and calibration.has_distortion:
            image = calibration.undistort(image)
        yield frame.stamp_ns, CameraFrame(frame.index, (frame.stamp_ns - origin_ns) / NS_PER_S, image)
    if not indices or indices[-1] == recording.scan.stamps_ns.size - 1:
        while next_missed is not None:
            yield next_missed, None
            next_missed = next(missed, None)


def replay_recording(recording: Recording, *, selection: FrameSelection | None = None,
                     calibration: CameraCalibration | None = None,
                     on_frame: Callable[[GapFlytMission, FrameOutput, CameraFrame | None, VehicleState], None]
                     | None = None,
                     ) -> ReplayResult:
    """Run the onboard mission over `recording` and log what it made of every frame.

    Parameters
    ----------
    recording : Recording
        From :func:`open_recording`.
    selection : FrameSelection, optional
        The images to hand over (default all); the replay starts at the
        odometry tick of the first (a flight that ``fly --record`` wrote,
        selected from its first image, at its first tick, as it was flown)
        and, with ``frames``, ends at the last.
    calibration : CameraCalibration, optional
        Undistorts each image when it has distortion.
    on_frame : callable, optional
        ``on_frame(mission, output, frame, estimate)`` after each delivered
        frame, as the harness's (``mission.frames[-1]``, when there is one,
        is the frame's record, with its overlays); the mission's records are
        dropped after the call, so memory stays bounded.

    Returns
    -------
    ReplayResult
    """
    t0 = time.perf_counter()
    scan, track = recording.scan, recording.scan.odometry
    indices = plan_bag_frames(scan, selection or FrameSelection())
    ticks = np.arange(track.stamps_ns.size)
    first = int(np.searchsorted(track.stamps_ns, scan.stamps_ns[indices[0]], side="right")) - 1
    if recording.document is not None and _from_the_start(selection):
        first = 0  # a recorded flight replays from its first tick, before its first image, as it was flown
    ticks = ticks[max(first, 0):]
    if selection is not None and selection.frames is not None:
        ticks = ticks[track.stamps_ns[ticks] <= scan.stamps_ns[indices[-1]]]
    origin = int(track.stamps_ns[ticks[0]])
    mission = _build_mission(recording)
    frames = _frames(recording, indices, origin, calibration)
    pending = next(frames, None)
    outputs, commands, skipped = [], [], 0
    for position, i in enumerate(ticks):
        estimate = _estimate(track, int(i), origin)
        mission.update(estimate)
        if mission.status is not None:
            break
        end = track.stamps_ns[ticks[position + 1]] if position + 1 < ticks.size else None
        while pending is not None and (end is None or pending[0] < end):
            if pending[0] >= track.stamps_ns[i] and mission.wants_frame:
                output = deliver_frame(mission, pending[1], estimate)
                outputs.append(output)
                if on_frame is not None:
                    on_frame(mission, output, pending[1], estimate)
                mission.frames.clear()
            else:
                skipped += 1
            pending = next(frames, None)
        commands.append((estimate.time_s, command_values(mission.command)))
    last = int(track.stamps_ns[ticks[min(position, ticks.size - 1)]])
    return ReplayResult(outputs=outputs, commands=commands, status=mission.status, phase_times=mission.phase_times,
                        positions=track.positions[ticks[:position + 1]], skipped_frames=skipped,
                        duration_s=(last - origin) / NS_PER_S, wall_s=time.perf_counter() - t0)


def _from_the_start(selection: FrameSelection | None) -> bool:
    """Whether `selection` starts at the recording's first image."""
    return selection is None or (not selection.start and selection.start_time_s is None)


def _estimate(track, i: int, origin_ns: int) -> VehicleState:
    """The state estimate of odometry message `i`, on the clock starting at `origin_ns`."""
    nan3 = np.full(3, np.nan)
    velocity = nan3 if track.velocities is None else track.velocities[i].copy()
    rates = nan3 if track.body_rates is None else track.body_rates[i].copy()
    return VehicleState((int(track.stamps_ns[i]) - origin_ns) / NS_PER_S, track.positions[i].copy(), velocity,
                        track.rotations[i].copy(), rates)
