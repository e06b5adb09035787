"""The simulation harness: the onboard mission flown on the simulated vehicle, judged with the ground truth.

Parts, each with one job, meet in one loop (:func:`simulate_mission`) the way
rotorpy's ``simulate(world, vehicle, controller, sensors, ...)`` joins them:

* the vehicle (:class:`gapflyt.sim.dynamics.Quadrotor`) integrates rotorpy's
  dynamics at ``physics_rate_hz``; its true state, as the odometry message
  an autopilot publishes (:class:`gapflyt.sim.odometry.OdometryMessage`:
  nanosecond stamp, quaternion, body-frame velocity), is the mission's estimate;
* the camera (:class:`gapflyt.sim.sensors.OnboardCamera`) renders frames
  from the true pose; the mission gets the frame, the harness keeps its
  ground truth (:class:`gapflyt.sim.sensors.FrameTruth`);
* the mission (:class:`gapflyt.mission.GapFlytMission`) is the flight code:
  perception, tracking and the controller;
* the judge (:class:`gapflyt.sim.judge.CrossingJudge`) checks the ellipsoid
  against the walls after every physics step.

Each tick: the mission's phase logic with the estimate, a frame if one is
due and the mission wants it, one physics step with the mission's command,
the judge. A :class:`gapflyt.sim.recording.FlightRecorder`, when given,
writes every estimate, frame and command as a ROS bag.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from gapflyt.control.visual_servo import make_visual_servo
from gapflyt.errors import GapflytError, InvalidInputError
from gapflyt.mission.config import MissionConfig
from gapflyt.mission.outcome import AcceptedDetection
from gapflyt.mission.state_machine import GapFlytMission
from gapflyt.mission.status import ExitStatus
from gapflyt.perception.gapsize import GapSize
from gapflyt.perception.metrics import score_detection
from gapflyt.sim.dynamics import Quadrotor, QuadrotorInterface
from gapflyt.sim.flight import FlightScene
from gapflyt.sim.flightlog import command_values, deliver_frame
from gapflyt.sim.judge import Crossing, CrossingJudge
from gapflyt.sim.odometry import OdometryMessage
from gapflyt.sim.recording import FlightRecorder
from gapflyt.sim.render import Effects
from gapflyt.sim.sensors import FrameTruth, OnboardCamera
from gapflyt.sim.settings import SimulationSettings
from gapflyt.vehicle.camera_mount import CameraFrame, CameraMount
from gapflyt.vehicle.state import VehicleState

__all__ = ["MissionResult", "simulate_mission", "fly_mission"]

#: A speed above this means the simulation diverged, m/s.
MAX_PLAUSIBLE_SPEED_MPS = 30.0

#: The judge's final verdicts and the exit status each gives.
_VERDICTS = {
    Crossing.COLLIDED: ExitStatus.COLLIDED_WITH_WALL,
    Crossing.REACHED_BACKGROUND: ExitStatus.REACHED_BACKGROUND,
    Crossing.PASSED: ExitStatus.PASSED_THROUGH_GAP,
}


@dataclass(eq=False)
class MissionResult:
    """Outcome and record of one simulated mission, with the ground truth beside it.

    Attributes
    ----------
    status : ExitStatus
    time_s : float
        Simulated time at the end, seconds.
    wall_s : float
        Wall-clock computation time of the run, seconds.
    cpu_s : float
        Processor time of the run, seconds (unlike `wall_s`, not inflated
        when other processes share the machine).
    path_length_m : float
    min_clearance_m : float or None
        Smallest clearance between the vehicle's sections and the gap outline
        while crossing (negative on a collision; None: never reached the wall).
    crossing_point_m : (float, float) or None
        Wall coordinates where the centre crossed the wall plane.
    gap_size : GapSize or None
        The metric estimate (None when no gap was detected).
    true_gap_size_m : (float, float) or None
        Width and height of the true gap's bounding box, metres.
    true_depth_m : float or None
        True depth of the foreground wall from the camera at the reference frame, metres.
    detection_iou : float or None
        IoU of the accepted opening with the true gap in its reference frame.
    scans : int
        Scans flown.
    redetections : int
    phase_times_s : list of (float, MissionPhase)
        When each phase began.
    times_s, positions, phases : ndarray (N,), ndarray (N, 3), list
        The trajectory, one row per physics step.
    crossing_speed_mps : float or None
        Speed when the centre crossed the wall plane, m/s.
    scan_positions : list of ndarray (3,)
        Positions of the scan frames.
    frames : list of FrameRecord
        Onboard frames with overlays (only when recorded).
    frame_outputs : list of FrameOutput
        What the mission made of each delivered frame (:mod:`gapflyt.sim.flightlog`).
    commands : list of (float, tuple)
        The command sent at each tick: time and :func:`gapflyt.sim.flightlog.command_values`.
    """

    status: ExitStatus
    time_s: float
    wall_s: float
    cpu_s: float
    path_length_m: float
    min_clearance_m: float | None
    crossing_point_m: tuple[float, float] | None
    gap_size: GapSize | None
    true_gap_size_m: tuple[float, float] | None
    true_depth_m: float | None
    detection_iou: float | None
    scans: int
    redetections: int
    phase_times_s: list
    times_s: np.ndarray
    positions: np.ndarray
    phases: list
    crossing_speed_mps: float | None = None
    scan_positions: list = field(default_factory=list)
    frames: list = field(default_factory=list)
    frame_outputs: list = field(default_factory=list)
    commands: list = field(default_factory=list)

    @property
    def success(self) -> bool:
        return self.status is ExitStatus.PASSED_THROUGH_GAP

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second of computation."""
        return self.time_s / self.wall_s if self.wall_s > 0 else math.inf

    def summary(self) -> dict:
        """JSON-ready figures of the run (no trajectory)."""
        gs = self.gap_size
        return {
            "status": self.status.name, "reason": self.status.value, "success": self.success,
            "time_s": self.time_s, "wall_s": self.wall_s, "cpu_s": self.cpu_s,
            "realtime_factor": self.realtime_factor,
            "crossing_speed_mps": self.crossing_speed_mps,
            "path_length_m": self.path_length_m, "min_clearance_m": self.min_clearance_m,
            "crossing_point_m": None if self.crossing_point_m is None else list(self.crossing_point_m),
            "estimated_gap_size_m": None if gs is None else [gs.width_m, gs.height_m],
            "estimated_depth_m": None if gs is None else gs.depth_m,
            "true_gap_size_m": None if self.true_gap_size_m is None else list(self.true_gap_size_m),
            "true_depth_m": self.true_depth_m, "detection_iou": self.detection_iou,
            "scans": self.scans, "redetections": self.redetections,
            "phases": [[t, p.value] for t, p in self.phase_times_s],
        }


class _GroundTruth:
    """The harness's record of a run: trajectory, frame truths and the scores of the mission's detections."""

    def __init__(self, flight: FlightScene, state: VehicleState, mission: GapFlytMission):
        self.flight = flight
        self.times, self.positions, self.phases = [0.0], [state.position.copy()], [mission.phase]
        # A detection's reference frame is among the frames of its scan.
        self.frames: deque[FrameTruth] = deque(maxlen=mission.scan_window_frames)
        self.scored = 0
        self.detection_iou: float | None = None
        self.true_depth_m: float | None = None
        self.crossing_speed_mps: float | None = None
        self.frame_outputs: list = []
        self.commands: list = []

    def log(self, state: VehicleState, mission: GapFlytMission) -> None:
        self.times.append(state.time_s)
        self.positions.append(state.position.copy())
        self.phases.append(mission.phase)

    def score(self, detections: list[AcceptedDetection]) -> None:
        """Score the detections the mission accepted since the last call against their reference frames."""
        for det in detections[self.scored:]:
            truth = next(t for t in self.frames if t.index == det.frame_index)
            self.detection_iou = float(score_detection(truth.gap_mask, det.opening).iou)
            if det.gap_size is not None:
                fg = self.flight.scene.foreground
                self.true_depth_m = float((fg.center - truth.pose.position) @ -fg.normal)
        self.scored = len(detections)


def simulate_mission(flight: FlightScene, mission: GapFlytMission, vehicle: Quadrotor, camera: OnboardCamera,
                     judge: CrossingJudge, *, recorder: FlightRecorder | None = None,
                     on_frame: Callable | None = None) -> MissionResult:
    """Fly `mission` on `vehicle` in `flight` until it ends, and judge it.

    Parameters
    ----------
    flight : FlightScene
        The scene (for the truth: gap size, wall depth).
    mission : GapFlytMission
        The onboard mission, built on `vehicle`'s interface and `camera`'s mount.
    vehicle : Quadrotor
        Reset at the start position; its true state is the mission's estimate.
    camera : OnboardCamera
        Renders `flight`'s scene.
    judge : CrossingJudge
        Watches `vehicle`'s body against `flight`'s walls.
    recorder : FlightRecorder, optional
        Open and started; gets every estimate, delivered frame and command.
    on_frame : callable, optional
        ``on_frame(mission, output, frame, estimate)`` after each delivered
        frame (its :class:`~gapflyt.sim.flightlog.FrameOutput`; `frame` None
        when none could be taken), e.g. to log it (``fly --rerun``).

    Returns
    -------
    MissionResult
        Ends on the mission's own status, the judge's verdict, the time limit
        (``mission.config.time_limit_s``) or a diverged state.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    state = vehicle.state
    truth = _GroundTruth(flight, state, mission)
    status = None
    while status is None:
        odometry = OdometryMessage.from_state(state)
        estimate = odometry.estimate()
        if recorder is not None:
            recorder.odometry(odometry)
        mission.update(estimate)
        if mission.status is not None:
            status = mission.status
            break
        if camera.due(state.time_s) and mission.wants_frame:
            frame = _capture_and_deliver(camera, state, estimate, mission, truth, recorder)
            if on_frame is not None:
                on_frame(mission, truth.frame_outputs[-1], frame, estimate)
        truth.commands.append((estimate.time_s, command_values(mission.command)))
        if recorder is not None:
            recorder.command(estimate.time_s, mission.command)
        try:
            state = vehicle.step(mission.command)
        except (ValueError, FloatingPointError, GapflytError):
            status = ExitStatus.OUT_OF_CONTROL
            break
        truth.log(state, mission)
        if not state.is_finite() or np.linalg.norm(state.velocity) > MAX_PLAUSIBLE_SPEED_MPS:
            status = ExitStatus.OUT_OF_CONTROL
            break
        status = _judge(judge, state, truth, mission.config.time_limit_s)
    return _result(status, state, truth, mission, judge, time.perf_counter() - t0, time.process_time() - c0)


def _capture_and_deliver(camera: OnboardCamera, state: VehicleState, estimate: VehicleState,
                         mission: GapFlytMission, truth: _GroundTruth,
                         recorder: FlightRecorder | None) -> CameraFrame | None:
    """Render the frame of the true `state` and hand it to the mission with `estimate`, stamped with its time."""
    captured = camera.capture(state)
    frame = None
    if captured is not None:
        truth.frames.append(captured[1])
        # The camera driver stamps the frame on the odometry's clock, in whole nanoseconds.
        frame = CameraFrame(captured[0].index, estimate.time_s, captured[0].image)
    truth.frame_outputs.append(deliver_frame(mission, frame, estimate))
    truth.score(mission.detections)
    if recorder is not None:
        recorder.frame(frame, estimate.time_s, mission)
    return frame


def _judge(judge: CrossingJudge, state: VehicleState, truth: _GroundTruth, time_limit_s: float) -> ExitStatus | None:
    """The judge's verdict after a physics step (None: flying on); notes the speed at the wall plane."""
    crossed = judge.crossing_point_m
    verdict = judge.update(state.position, state.rotation)
    if crossed is None and judge.crossing_point_m is not None:
        truth.crossing_speed_mps = float(np.linalg.norm(state.velocity))
    if verdict in _VERDICTS:
        return _VERDICTS[verdict]
    return ExitStatus.TIMEOUT if state.time_s >= time_limit_s else None


def _result(status: ExitStatus, state: VehicleState, truth: _GroundTruth, mission: GapFlytMission,
            judge: CrossingJudge, wall_s: float, cpu_s: float) -> MissionResult:
    pos = np.asarray(truth.positions)
    gap = truth.flight.scene.gap_polygon
    true_size = None
    if gap is not None:
        b = gap.bounds
        true_size = (float(b[2] - b[0]), float(b[3] - b[1]))
    clearance = judge.min_clearance_m
    return MissionResult(
        status=status, time_s=float(state.time_s), wall_s=wall_s, cpu_s=cpu_s,
        crossing_speed_mps=truth.crossing_speed_mps,
        path_length_m=float(np.sum(np.linalg.norm(np.diff(pos, axis=0), axis=1))),
        min_clearance_m=None if math.isinf(clearance) else float(clearance),
        crossing_point_m=judge.crossing_point_m, gap_size=mission.gap_size, true_gap_size_m=true_size,
        true_depth_m=truth.true_depth_m, detection_iou=truth.detection_iou, scans=mission.scans,
        redetections=mission.redetections, phase_times_s=mission.phase_times, times_s=np.asarray(truth.times),
        positions=pos, phases=truth.phases, scan_positions=mission.scan_positions, frames=mission.frames,
        frame_outputs=truth.frame_outputs, commands=truth.commands,
    )


def fly_mission(flight: FlightScene, config: MissionConfig | None = None, seed: int = 0, *,
                mount: CameraMount | None = None, simulation: SimulationSettings | None = None,
                record_frames: bool = False, record=None, overwrite: bool = False,
                on_frame: Callable | None = None) -> MissionResult:
    """Fly the whole GapFlyt mission in `flight` with the default parts, and judge it.

    The parts: a :class:`Quadrotor` (Bebop 2 + TX2) with the config's
    control abstraction and tilt limit, the simulation's physics rate and the
    scene's wind; an :class:`OnboardCamera` with the simulation's noise,
    exposure and readout;
    the visual servo for the control abstraction; a :class:`CrossingJudge`.

    Parameters
    ----------
    flight : FlightScene
        Scene, start position and wind (:func:`gapflyt.sim.flight.random_flight_scene`).
    config : MissionConfig, optional
    seed : int
        Seeds the camera noise.
    mount : CameraMount, optional
        Camera intrinsics and extrinsics; default 576×384, 70°, at the nose.
    simulation : SimulationSettings, optional
        Physics rate and the camera's noise, blur and rolling shutter (default: the defaults).
    record_frames : bool
        Keep every onboard frame with overlays (for the video; costs memory).
    record : str or Path, optional
        Write the flight as a ROS bag there (``.mcap``/``.db3``: ROS 2, ``.bag``: ROS 1;
        see :mod:`gapflyt.sim.recording`); written only when the flight ends without error.
    overwrite : bool
        Replace an existing bag at `record`.
    on_frame : callable, optional
        As :func:`simulate_mission`'s.

    Returns
    -------
    MissionResult

    Raises
    ------
    InvalidInputError
        A bad `flight` or `record` path (checked before the flight).
    """
    if not isinstance(flight, FlightScene):
        raise InvalidInputError(f"flight must be a FlightScene, got {type(flight).__name__}")
    config = config or MissionConfig()
    mount = mount or CameraMount()
    sim = simulation or SimulationSettings()
    if not isinstance(sim, SimulationSettings):
        raise InvalidInputError(f"simulation must be a SimulationSettings, got {type(sim).__name__}")
    vehicle = Quadrotor(control_abstraction=config.control_abstraction, max_tilt_deg=config.max_tilt_deg,
                        physics_rate_hz=sim.physics_rate_hz, wind_mps=flight.wind_mps)
    vehicle.reset(flight.start_position)
    camera = OnboardCamera(flight.scene, mount, Effects(noise_sigma=sim.noise_sigma), seed=int(seed),
                           exposure_s=sim.exposure_s, readout_s=sim.readout_s)
    interface = QuadrotorInterface(vehicle)
    controller = make_visual_servo(config.control_abstraction, vehicle.mass_kg, config.max_tilt_deg)
    mission = GapFlytMission(config, interface, mount, controller, record_frames=record_frames)
    judge = CrossingJudge(flight.scene, vehicle.body)
    if record is None:
        return simulate_mission(flight, mission, vehicle, camera, judge, on_frame=on_frame)
    with FlightRecorder(record, overwrite=overwrite) as recorder:
        recorder.start(config, mount, record_frames=record_frames,
                       extra={"seed": int(seed), "flight": flight.to_dict(), "simulation": dataclasses.asdict(sim)})
        return simulate_mission(flight, mission, vehicle, camera, judge, recorder=recorder, on_frame=on_frame)
