"""The GapFlyt mission in simulation: hover → scan → detect → align → approach → traverse.

Parts, each with one job, meet in one loop (:func:`fly_mission`) the way
rotorpy's ``simulate`` joins vehicle, controller and world:

* the vehicle (:class:`gapflyt.vehicle.Quadrotor`) integrates rotorpy's
  dynamics at ``physics_rate_hz``;
* the onboard camera (:class:`gapflyt.vehicle.OnboardCamera`) renders 30 Hz
  frames from the true pose;
* perception: TS²P on the scan (:func:`gapflyt.detect.detect_gap`), the
  metric size from the odometry (:mod:`gapflyt.gapsize`), the tracker
  (:class:`gapflyt.track.GapTracker`);
* the controller (:mod:`gapflyt.control`) turns the image error into commands
  once per frame;
* the judge (:class:`gapflyt.judge.CrossingJudge`) checks the ellipsoid
  against the walls after every physics step.

Failsafes: a failed or doubtful detection starts another scan (at most
``max_scans``), then the vehicle hovers and the run ends ABORTED_NO_GAP; a
gap too small for the vehicle is refused (GAP_TOO_SMALL); a lost track stops
the forward motion, the vehicle hovers and scans again (at most
``max_redetections`` times). The vehicle only moves towards the wall while the
gap is tracked; within ``commit_distance_m`` of the wall it can no longer stop
and flies on straight if the tracker gives out.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field

import numpy as np

from gapflyt.control.controller_template import Observation, ServoTarget, level_axes
from gapflyt.control.visual_servo import (
    VisualServoAttitudePID,
    VisualServoVelocityPID,
    velocity_hold_thrust_attitude,
)
from gapflyt.errors import GapflytError, InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, Pose
from gapflyt.perception.detect import DEFAULT_FALLBACK_FLOW as ACCURATE_FLOW_METHOD
from gapflyt.perception.detect import detect_gap
from gapflyt.perception.gapsize import (
    GapSize,
    metric_gap_size,
    scan_translations,
    wall_depth_from_scan,
)
from gapflyt.perception.metrics import score_detection
from gapflyt.sim.dynamics import Quadrotor
from gapflyt.sim.flight import FlightScene
from gapflyt.sim.judge import Crossing, CrossingJudge
from gapflyt.sim.sensors import OnboardCamera
from gapflyt.track.tracker import GapTracker, TrackState
from gapflyt.vehicle.camera_mount import CameraFrame, CameraMount
from gapflyt.vehicle.state import VehicleState

__all__ = ["ExitStatus", "MissionPhase", "MissionConfig", "FrameRecord", "MissionResult", "fly_mission"]


class ExitStatus(enum.Enum):
    """Why a mission ended (after rotorpy's ``ExitStatus``)."""

    PASSED_THROUGH_GAP = "passed through the gap"
    COLLIDED_WITH_WALL = "collided with the foreground wall"
    REACHED_BACKGROUND = "reached the background wall"
    ABORTED_NO_GAP = "aborted: no gap detected in any scan; hovering"
    GAP_TOO_SMALL = "refused: the gap is too small for the vehicle; hovering"
    TRACK_LOST = "aborted: the gap was lost and not found again; hovering"
    TIMEOUT = "timeout: the mission's time limit was reached"
    OUT_OF_CONTROL = "failure: the vehicle's state became invalid"

    @property
    def safe(self) -> bool:
        """True when the vehicle ended unharmed (passed, or hovering after an abort)."""
        return self in (ExitStatus.PASSED_THROUGH_GAP, ExitStatus.ABORTED_NO_GAP, ExitStatus.GAP_TOO_SMALL,
                        ExitStatus.TRACK_LOST)


class MissionPhase(str, enum.Enum):
    """Stages of the mission; the value names them in words."""

    HOVER = "hover"
    SCAN = "active scan"
    ALIGN = "align"
    BACK_OFF = "back off for a run-up"
    APPROACH = "approach"
    TRAVERSE = "traverse"
    RECOVER = "stop and hover"
    HOLD = "hold (aborted)"


@dataclass(frozen=True)
class MissionConfig:
    """Everything a mission depends on besides the scene and the seed.

    Attributes
    ----------
    forward_speed_mps : float
        Speed of the approach, m/s.
    control_abstraction : {"cmd_vel", "cmd_ctatt"}
        Velocity commands (the Bebop's interface) or roll/pitch/thrust (the paper's policy).
    hover_s : float
        Hover before the first scan, seconds.
    scan_speed_mps, scan_step_m, scan_frames, scan_settle_s : float, float, int, float
        The active scan: speed along the X–Z diagonal, spacing of the frames
        used, N (frames besides the reference) and the time allowed for the
        attitude to settle after the start (so that Ω ≈ 0 while recording).
    max_scans : int
        Scans per detection before giving up.
    min_confidence : float
        Detections below this confidence count as failed.
    fit_margin_m : float
        Clearance required on every side of the vehicle when judging the gap's size, metres.
    align_tolerance_m : float
        The approach starts once the wall error is below this for `align_frames` frames, metres.
    align_frames : int
    align_timeout_s : float
        The approach starts anyway after this long, seconds.
    run_up : bool
        Back away from the wall, still tracking and servoing, when it is too
        close for the vehicle to reach `forward_speed_mps` before the gap
        (the scan happens at Z_F, often 1.5-3 m, and the tilt limit caps the
        acceleration). Without it a fast approach crosses the wall slower
        than asked.
    back_off_speed_mps : float
        Speed of the back-off, m/s.
    run_up_margin_m : float
        Distance added to the set-point's speed-up distance for the velocity
        loop's lag, metres.
    max_back_off_m : float
        Longest back-off, metres (the space behind the vehicle is not mapped).
    commit_distance_m : float
        Camera-to-wall distance below which the vehicle no longer stops, metres.
    lost_frames : int
        Frames without a fresh safe point that make the track lost.
    max_redetections : int
        Times the mission stops and re-detects after losing the track.
    hold_s : float
        Hover after an abort before the run ends, seconds.
    time_limit_s : float
        Simulated time after which the run ends as TIMEOUT.
    max_tilt_deg : float
        Tilt the vehicle's autopilot allows, degrees.
    physics_rate_hz : float
    flow : str
        Optical flow backend of TS²P.
    refine : bool or str
        Boundary refinement of TS²P.
    noise_sigma : float
        Camera noise, grey levels.
    exposure_s, readout_s : float
        Motion blur (exposure time) and rolling shutter (readout time) of the
        onboard camera, seconds; 0 turns each off (see
        :class:`gapflyt.vehicle.OnboardCamera`).
    """

    forward_speed_mps: float = 2.5
    control_abstraction: str = "cmd_vel"
    hover_s: float = 0.3
    scan_speed_mps: float = 0.3
    scan_step_m: float = 0.03
    scan_frames: int = 4
    scan_settle_s: float = 0.4
    max_scans: int = 3
    min_confidence: float = 0.5
    fit_margin_m: float = 0.0
    align_tolerance_m: float = 0.015
    align_frames: int = 6
    align_timeout_s: float = 4.0
    run_up: bool = True
    back_off_speed_mps: float = 1.0
    run_up_margin_m: float = 0.4
    max_back_off_m: float = 4.0
    commit_distance_m: float = 0.6
    lost_frames: int = 6
    max_redetections: int = 2
    hold_s: float = 0.5
    time_limit_s: float = 30.0
    max_tilt_deg: float = 12.0
    physics_rate_hz: float = 120.0
    # The vehicle hovers while it detects, so the slower, more accurate flow
    # costs nothing in flight and its better contour gives a better metric size.
    flow: str = ACCURATE_FLOW_METHOD
    refine: bool | str = True
    noise_sigma: float = 2.0
    exposure_s: float = 0.0
    readout_s: float = 0.0

    def __post_init__(self):
        if not (math.isfinite(self.forward_speed_mps) and 0 < self.forward_speed_mps <= 10):
            raise InvalidInputError(f"forward_speed_mps must lie in (0, 10] m/s, got {self.forward_speed_mps!r}")
        if self.control_abstraction not in ("cmd_vel", "cmd_ctatt"):
            raise InvalidInputError(f"control_abstraction must be cmd_vel or cmd_ctatt, got {self.control_abstraction!r}")
        for name in ("run_up_margin_m", "max_back_off_m", "exposure_s", "readout_s"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise InvalidInputError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if int(self.scan_frames) < 1 or int(self.max_scans) < 1:
            raise InvalidInputError("scan_frames and max_scans must be at least 1")
        for name in ("scan_speed_mps", "scan_step_m", "time_limit_s", "commit_distance_m", "back_off_speed_mps"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise InvalidInputError(f"{name} must be positive, got {getattr(self, name)!r}")


@dataclass(frozen=True, eq=False)
class FrameRecord:
    """One onboard frame with what the mission made of it (for the video)."""

    time_s: float
    image: np.ndarray
    phase: MissionPhase
    safe_point_px: tuple[float, float] | None
    body_point_px: tuple[float, float] | None
    contour_px: np.ndarray | None


@dataclass(eq=False)
class MissionResult:
    """Outcome and record of one mission.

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
    true_depth_m : float
        True depth of the foreground wall from the camera at the reference frame, metres.
    detection_iou : float or None
        IoU of the accepted opening with the true gap in its reference frame.
    crossing_speed_mps : float or None
        Speed when the centre crossed the wall plane, m/s.
    scans : int
        Scans flown.
    redetections : int
    phase_times_s : list of (float, MissionPhase)
        When each phase began.
    times_s, positions, phases : ndarray, ndarray (N, 3), list
        The trajectory, one row per physics step.
    frames : list of FrameRecord
        Onboard frames with overlays (only when recorded).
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


def _make_controller(config: MissionConfig, vehicle: Quadrotor):
    if config.control_abstraction == "cmd_vel":
        return VisualServoVelocityPID()
    return VisualServoAttitudePID(vehicle.mass_kg, max_tilt_deg=config.max_tilt_deg)


def _velocity_command(config: MissionConfig, vehicle: Quadrotor, odometry: VehicleState, velocity) -> dict:
    """Fly the world velocity `velocity` (3,) with the vehicle's control abstraction."""
    if config.control_abstraction == "cmd_vel":
        return {"cmd_v": np.asarray(velocity, dtype=float)}
    return velocity_hold_thrust_attitude(odometry, velocity, vehicle.mass_kg, max_tilt_deg=config.max_tilt_deg)


def _hover_command(config: MissionConfig, vehicle: Quadrotor, odometry: VehicleState) -> dict:
    return _velocity_command(config, vehicle, odometry, np.zeros(3))


@dataclass
class _Track:
    """What the mission knows about the gap once it is detected."""

    tracker: GapTracker
    wall_point: np.ndarray  # a point of the wall on the reference optical axis, world
    wall_normal: np.ndarray  # wall normal (towards the wall), world: the level heading
    reference_rotation: np.ndarray  # camera-to-world rotation of the reference frame
    best_point_px: np.ndarray  # the safest point in the reference frame, pixels
    correction_px: np.ndarray = field(default_factory=lambda: np.zeros(2))
    stale_frames: int = 0


#: Phases in which every frame is tracked and the servo runs.
_SERVO_PHASES = (MissionPhase.ALIGN, MissionPhase.BACK_OFF, MissionPhase.APPROACH, MissionPhase.TRAVERSE)


class _Mission:
    """State of one mission run; :func:`fly_mission` drives it."""

    def __init__(self, flight: FlightScene, config: MissionConfig, mount: CameraMount, seed: int,
                 record_frames: bool):
        from gapflyt.sim.render import Effects

        self.flight, self.config, self.mount = flight, config, mount
        self.camera_model: PinholeCamera = mount.camera
        self.vehicle = Quadrotor(control_abstraction=config.control_abstraction, max_tilt_deg=config.max_tilt_deg,
                                 physics_rate_hz=config.physics_rate_hz, wind_mps=flight.wind_mps)
        self.state = self.vehicle.reset(flight.start_position)
        self.camera = OnboardCamera(flight.scene, mount, Effects(noise_sigma=config.noise_sigma), seed=seed,
                                    exposure_s=config.exposure_s, readout_s=config.readout_s)
        self.controller = _make_controller(config, self.vehicle)
        self.judge = CrossingJudge(flight.scene, self.vehicle.body)
        self.record_frames = record_frames
        self.command = _hover_command(config, self.vehicle, self.state)
        self.phase = MissionPhase.HOVER
        self.phase_start = 0.0
        self.phase_times: list = [(0.0, MissionPhase.HOVER)]
        self.status: ExitStatus | None = None
        self.abort_status: ExitStatus | None = None
        self.scans = 0
        self.scan_attempts = 0
        self.redetections = 0
        self.scan_frames: list[tuple[CameraFrame, VehicleState]] = []
        self.scan_direction = 1.0
        self.scan_positions: list = []
        self.track: _Track | None = None
        self.gap_size: GapSize | None = None
        self.detection_iou: float | None = None
        self.true_depth: float | None = None
        self.aligned_frames = 0
        self.back_off_start: np.ndarray | None = None
        # Camera-to-wall distance from which the vehicle reaches the forward
        # speed at the wall, less the drift back while the back-off stops.
        self.run_up_distance_m = (self.vehicle.speed_up_distance_m(config.forward_speed_mps) + config.run_up_margin_m
                                  + self.vehicle.speed_up_distance_m(0.0, -config.back_off_speed_mps))
        self.crossing_speed: float | None = None
        self.frames: list[FrameRecord] = []

    # ----------------------------------------------------------------- phases
    def enter(self, phase: MissionPhase) -> None:
        self.phase = phase
        self.phase_start = self.state.time_s
        self.phase_times.append((self.state.time_s, phase))
        self.controller.reset()

    def abort(self, status: ExitStatus) -> None:
        self.abort_status = status
        self.track = None
        self.command = _hover_command(self.config, self.vehicle, self.state)
        self.enter(MissionPhase.HOLD)

    def start_scan(self) -> None:
        self.scans += 1
        self.scan_attempts += 1
        self.scan_frames = []
        self.track = None
        self.enter(MissionPhase.SCAN)

    @property
    def needs_frames(self) -> bool:
        if self.phase is MissionPhase.SCAN:
            return self.state.time_s - self.phase_start >= self.config.scan_settle_s
        return self.phase in _SERVO_PHASES or (
            self.record_frames and self.phase is not MissionPhase.HOLD)

    def scan_command(self) -> dict:
        d = np.array([1.0, 0.0, 1.0]) / math.sqrt(2.0) * self.scan_direction
        return _velocity_command(self.config, self.vehicle, self.state, self.config.scan_speed_mps * d)

    # ---------------------------------------------------------------- per step
    def before_step(self) -> None:
        """Phase logic that runs on the physics clock (not tied to frames)."""
        t = self.state.time_s - self.phase_start
        if self.phase is MissionPhase.HOVER and t >= self.config.hover_s:
            self.start_scan()
        if self.phase is MissionPhase.SCAN:
            self.command = self.scan_command()
        elif self.phase is MissionPhase.RECOVER:
            self.command = _hover_command(self.config, self.vehicle, self.state)
            if np.linalg.norm(self.state.velocity) < 0.05 or t > 2.0:
                self.scan_direction = -self.scan_direction
                self.scan_attempts = 0
                self.start_scan()
        elif self.phase is MissionPhase.HOLD:
            self.command = _hover_command(self.config, self.vehicle, self.state)
            if t >= self.config.hold_s:
                self.status = self.abort_status

    def on_frame(self, frame: CameraFrame | None) -> None:
        if self.phase is MissionPhase.SCAN:
            if frame is not None:
                self.scan_frames.append((frame, self.state))
                self.scan_positions.append(self.state.position.copy())
            spacing = max(1, round(self.config.scan_step_m * self.mount.frame_rate_hz / self.config.scan_speed_mps))
            if len(self.scan_frames) >= self.config.scan_frames * spacing + 1:
                self.detect(spacing)
        elif self.phase in _SERVO_PHASES:
            self.servo(frame)
        if self.record_frames and frame is not None:
            self.record(frame)

    # -------------------------------------------------------------- detection
    def detect(self, spacing: int) -> None:
        chosen = self.scan_frames[::spacing][: self.config.scan_frames + 1]
        ref_i = len(chosen) // 2
        ref_frame, ref_state = chosen[ref_i]
        others = [c for i, c in enumerate(chosen) if i != ref_i]
        # TS²P wants a scan without rotation (Ω ≈ 0); what rotation the
        # autopilot leaves (a few tenths of a degree, i.e. pixels of flow, as
        # the attitude settles) the IMU removes: every scan frame is warped to
        # the reference frame's attitude.
        ref_pose = self.mount.pose_of(ref_state)
        other_poses = [self.mount.pose_of(s) for _, s in others]
        scan_images = [self.derotated(f.image, pose, ref_pose.rotation)[0] for (f, _), pose in zip(others, other_poses)]
        try:
            det = detect_gap(ref_frame.image, scan_images, flow=self.config.flow,
                             refine=self.config.refine, max_workers=1)
        except InvalidInputError:
            det = None
        # Scan back along the same diagonal next time.
        self.scan_direction = -self.scan_direction
        if det is None or not det.found or det.confidence < self.config.min_confidence:
            if self.scan_attempts < self.config.max_scans:
                self.start_scan()
            else:
                self.abort(ExitStatus.ABORTED_NO_GAP if self.track is None and self.redetections == 0
                           else ExitStatus.TRACK_LOST)
            return
        self.detection_iou = float(score_detection(ref_frame.gap_mask, det.opening).iou)
        # Odometry poses of the camera (the true state stands in for the Bebop's estimate).
        translations = scan_translations(ref_pose, other_poses)
        try:
            depth = wall_depth_from_scan(det.mean_flow_magnitude, det.opening, translations, self.camera_model)
            size = metric_gap_size(det.opening, depth, self.camera_model, self.vehicle.body, self.config.fit_margin_m)
        except InvalidInputError:
            self.abort(ExitStatus.ABORTED_NO_GAP)
            return
        self.gap_size = size
        fg = self.flight.scene.foreground
        self.true_depth = float((fg.center - ref_pose.position) @ -fg.normal)
        if not size.fits:
            self.abort(ExitStatus.GAP_TOO_SMALL)
            return
        try:
            tracker = GapTracker(ref_frame.image, det.opening, fps=self.mount.frame_rate_hz)
        except InvalidInputError:
            self.abort(ExitStatus.ABORTED_NO_GAP)
            return
        axis = ref_pose.rotation[:, 2]
        # The wall is taken to face the vehicle's heading (fronto-parallel, as in the paper).
        heading = level_axes(ref_state)[0]
        self.track = _Track(
            tracker=tracker, wall_point=ref_pose.position + depth * axis, wall_normal=heading,
            reference_rotation=ref_pose.rotation,
            best_point_px=np.asarray(size.fit_center_px, dtype=float),
        )
        # Catch the tracker up with the frames taken since the reference frame.
        self.enter(MissionPhase.ALIGN)
        self.aligned_frames = 0
        for f, s in self.scan_frames:
            if f.index > ref_frame.index:
                tracker.step(self.stabilised(f.image, self.mount.pose_of(s))[0])

    def derotated(self, image: np.ndarray, camera_pose: Pose, reference_rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`image` re-rendered for the attitude `reference_rotation`, and the homography used.

        The odometry's attitude (the IMU) gives ``H = K R_ref^T R K^-1``, exact
        for the rotational part of the motion: what is left is the
        translation-only motion that TS²P and the FOE model assume.
        """
        import cv2

        k = self.camera_model.K
        h = k @ reference_rotation.T @ camera_pose.rotation @ np.linalg.inv(k)
        size = (self.camera_model.width, self.camera_model.height)
        return cv2.warpPerspective(image, h, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE), h

    def stabilised(self, image: np.ndarray, camera_pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """The gray frame derotated to the tracked reference attitude (see :meth:`derotated`).

        The tracker then sees the translation-only motion its FOE model
        assumes even while the vehicle pitches to accelerate.
        """
        import cv2

        gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        return self.derotated(gray, camera_pose, self.track.reference_rotation)

    # ---------------------------------------------------------------- servoing
    def target_for(self, frame: CameraFrame | None) -> ServoTarget | None:
        """Track the gap into `frame`; the servo target, or None when the safe point is not fresh."""
        tr = self.track
        if tr is None or frame is None:
            return None
        odo = self.state
        cam_pose = self.mount.pose_of(odo)
        stable, homography = self.stabilised(frame.image, cam_pose)
        step = tr.tracker.step(stable)
        if step.state is TrackState.LOST or step.safe_point_filtered is None:
            tr.stale_frames += 1
            return None
        # NO_MOTION holds the safe point for a good reason (nothing moved);
        # only frames whose motion could not be fitted count towards "lost".
        stale = step.safe_point_stale and step.state is not TrackState.NO_MOTION
        tr.stale_frames = tr.stale_frames + 1 if stale else 0
        if tr.stale_frames >= self.config.lost_frames:
            return None
        # The tracker's safe point is the median of the opening's visible part;
        # aim instead at the safest point, mapped by the same label set's
        # similarity, and keep the tracker's filtering of that set's motion.
        matrix = step.background_matrix if step.safe_point_source == "background" else step.foreground_matrix
        best = matrix @ np.array([*tr.best_point_px, 1.0])
        if step.safe_point_raw is not None:
            tr.correction_px = best - np.asarray(step.safe_point_raw)
        safe = np.asarray(step.safe_point_filtered) + tr.correction_px
        # The wall point straight ahead of the centre of mass, seen by the stabilised camera.
        along = float((tr.wall_point - odo.position) @ tr.wall_normal)
        ahead = odo.position + along * tr.wall_normal
        body_px, _ = self.camera_model.project(ahead, Pose(cam_pose.position, tr.reference_rotation))
        cam_depth = float((tr.wall_point - cam_pose.position) @ tr.wall_normal)
        if not np.all(np.isfinite(body_px)) or cam_depth <= 0:
            return None
        self._last_overlay = (tuple(safe), tuple(body_px[0]), step, homography)
        return ServoTarget(tuple(map(float, safe)), tuple(map(float, body_px[0])), cam_depth, self.camera_model.fx)

    def needs_run_up(self) -> bool:
        """True while the wall is too close to reach the forward speed and the back-off may go on."""
        if not self.config.run_up or self.camera_distance() >= self.run_up_distance_m:
            return False
        if self.back_off_start is None or self.phase is not MissionPhase.BACK_OFF:
            return True
        return float(np.linalg.norm(self.state.position - self.back_off_start)) < self.config.max_back_off_m

    def camera_distance(self) -> float:
        tr = self.track
        return float((tr.wall_point - self.mount.pose_of(self.state).position) @ tr.wall_normal)

    def servo(self, frame: CameraFrame | None) -> None:
        cfg = self.config
        self._last_overlay = None
        target = self.target_for(frame)
        lost = self.track is None or self.track.stale_frames >= cfg.lost_frames
        if self.phase is not MissionPhase.TRAVERSE and self.camera_distance() < cfg.commit_distance_m:
            self.enter(MissionPhase.TRAVERSE)
        if self.phase is MissionPhase.TRAVERSE:
            # Committed: no room to stop. Servo while the gap is tracked, else fly straight on.
            obs = Observation(self.state.time_s, frame, self.state, None if lost else target)
            self.command = self.controller.update(self.state.time_s, obs, cfg.forward_speed_mps)
            return
        if lost:
            if self.redetections < cfg.max_redetections:
                self.redetections += 1
                self.track = None
                self.enter(MissionPhase.RECOVER)
                self.command = _hover_command(cfg, self.vehicle, self.state)
            else:
                self.abort(ExitStatus.TRACK_LOST)
            return
        obs = Observation(self.state.time_s, frame, self.state, target)
        if self.phase is MissionPhase.ALIGN:
            speed = 0.0
            if target is not None and np.linalg.norm(target.error_m) < cfg.align_tolerance_m:
                self.aligned_frames += 1
            else:
                self.aligned_frames = 0
            timed_out = self.state.time_s - self.phase_start > cfg.align_timeout_s
            if self.aligned_frames >= cfg.align_frames or timed_out:
                if self.needs_run_up():
                    self.back_off_start = self.state.position.copy()
                    self.enter(MissionPhase.BACK_OFF)
                else:
                    self.enter(MissionPhase.APPROACH)
        elif self.phase is MissionPhase.BACK_OFF:
            speed = -cfg.back_off_speed_mps if target is not None else 0.0
            if not self.needs_run_up():
                self.enter(MissionPhase.APPROACH)
        else:
            speed = cfg.forward_speed_mps if target is not None else 0.0
        self.command = self.controller.update(self.state.time_s, obs, speed)

    def record(self, frame: CameraFrame) -> None:
        import cv2

        overlay = getattr(self, "_last_overlay", None)
        safe = body = contour = None
        if overlay is not None:
            # Back from the stabilised camera to the raw frame.
            inv = np.linalg.inv(overlay[3])

            def to_raw(points):
                return cv2.perspectiveTransform(np.asarray(points, np.float64).reshape(-1, 1, 2), inv).reshape(-1, 2)

            safe, body = (tuple(p) for p in to_raw([overlay[0], overlay[1]]))
            cs, _ = cv2.findContours(overlay[2].opening.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            contour = to_raw(max(cs, key=cv2.contourArea).reshape(-1, 2)) if cs else None
        self.frames.append(FrameRecord(frame.time_s, frame.image, self.phase, safe, body, contour))


def fly_mission(flight: FlightScene, config: MissionConfig | None = None, seed: int = 0, *,
                mount: CameraMount | None = None, record_frames: bool = False) -> MissionResult:
    """Fly the whole GapFlyt mission in `flight` and judge it.

    Parameters
    ----------
    flight : FlightScene
        Scene, start position and wind (:func:`gapflyt.sim.flight.random_flight_scene`).
    config : MissionConfig, optional
    seed : int
        Seeds the camera noise.
    mount : CameraMount, optional
        Camera intrinsics and extrinsics; default 576×384, 70°, at the nose.
    record_frames : bool
        Keep every onboard frame with overlays (for the video; costs memory).

    Returns
    -------
    MissionResult
    """
    if not isinstance(flight, FlightScene):
        raise InvalidInputError(f"flight must be a FlightScene, got {type(flight).__name__}")
    config = config or MissionConfig()
    t0, c0 = time.perf_counter(), time.process_time()
    m = _Mission(flight, config, mount or CameraMount(), int(seed), record_frames)
    times, positions, phases = [0.0], [m.state.position.copy()], [m.phase]
    while m.status is None:
        m.before_step()
        if m.status is not None:
            break
        if m.camera.due(m.state.time_s) and m.needs_frames:
            m.on_frame(m.camera.capture(m.state))
        try:
            m.state = m.vehicle.step(m.command)
        except (ValueError, FloatingPointError, GapflytError):
            m.status = ExitStatus.OUT_OF_CONTROL
            break
        times.append(m.state.time_s)
        positions.append(m.state.position.copy())
        phases.append(m.phase)
        if not m.state.is_finite() or np.linalg.norm(m.state.velocity) > 30:
            m.status = ExitStatus.OUT_OF_CONTROL
            break
        crossed = m.judge.crossing_point_m
        verdict = m.judge.update(m.state.position, m.state.rotation)
        if crossed is None and m.judge.crossing_point_m is not None:
            m.crossing_speed = float(np.linalg.norm(m.state.velocity))
        if verdict is Crossing.COLLIDED:
            m.status = ExitStatus.COLLIDED_WITH_WALL
        elif verdict is Crossing.REACHED_BACKGROUND:
            m.status = ExitStatus.REACHED_BACKGROUND
        elif verdict is Crossing.PASSED:
            m.status = ExitStatus.PASSED_THROUGH_GAP
        elif m.state.time_s >= config.time_limit_s:
            m.status = ExitStatus.TIMEOUT
    pos = np.asarray(positions)
    gap = flight.scene.gap_polygon
    true_size = None
    if gap is not None:
        b = gap.bounds
        true_size = (float(b[2] - b[0]), float(b[3] - b[1]))
    clearance = m.judge.min_clearance_m
    return MissionResult(
        status=m.status, time_s=float(m.state.time_s), wall_s=time.perf_counter() - t0,
        cpu_s=time.process_time() - c0, crossing_speed_mps=m.crossing_speed,
        path_length_m=float(np.sum(np.linalg.norm(np.diff(pos, axis=0), axis=1))),
        min_clearance_m=None if math.isinf(clearance) else float(clearance),
        crossing_point_m=m.judge.crossing_point_m, gap_size=m.gap_size, true_gap_size_m=true_size,
        true_depth_m=m.true_depth, detection_iou=m.detection_iou, scans=m.scans, redetections=m.redetections,
        phase_times_s=m.phase_times, times_s=np.asarray(times), positions=pos, phases=phases,
        scan_positions=m.scan_positions, frames=m.frames,
    )
