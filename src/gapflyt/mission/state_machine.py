"""The onboard GapFlyt mission: hover → scan → detect → align → (back off) → approach → traverse.

:class:`GapFlytMission` is the flight code only: it is handed its parts (the
controller, the camera mount, the vehicle interface) and is driven tick by
tick with the state estimate and the camera frames, as on the real vehicle.
It never sees ground truth; a simulation harness
(:func:`gapflyt.sim.harness.simulate_mission`) or a real-vehicle adapter
drives it::

    mission.update(estimate)                  # every control tick
    if camera_frame_due and mission.wants_frame:
        mission.on_frame(frame, estimate)
    send(mission.command)                     # until mission.status is set

Failsafes: a failed or doubtful detection starts another scan (at most
``max_scans``), then the vehicle hovers and the mission ends ABORTED_NO_GAP;
a gap too small for the vehicle is refused (GAP_TOO_SMALL); a lost track
stops the forward motion, the vehicle hovers and scans again (at most
``max_redetections`` times). The vehicle only moves towards the wall while
the gap is tracked; within ``commit_distance_m`` of the wall it can no longer
stop and flies on straight if the tracker gives out.

Missing frames (a raw H.264 stream loses every frame up to its next key
frame): the target is predicted by the odometry for up to
:data:`~gapflyt.mission.gap_track.PREDICTION_HORIZON_S`; the approach flies on
meanwhile only while the vehicle could still stop short of the commit
distance should no frame come before the prediction expires, and brakes
otherwise; the tracker restarts from the odometry's prediction when frames
come back; a tracked aim point that strays from the first by half the
detected opening counts towards a lost track (hover and re-detect). A scan
window spans at most twice the scan's travel, and its frames are taken by
odometry where frames went missing; where a run of frames went missing in
a scan, the scan flies slower by the fraction of frames that arrive
(:class:`~gapflyt.mission.scan_detection.ScanArrival`).

References
----------
.. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
   "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
   For Quadrotor Flight", IEEE RA-L 2018, Sec. III-C (servoing on the
   tracked safe point) and Sec. IV (the mission).
"""

from __future__ import annotations

import math

import numpy as np

from gapflyt.control.controller_template import GapServoControllerTemplate, Observation, ServoTarget
from gapflyt.control.visual_servo import velocity_hold_thrust_attitude
from gapflyt.errors import InvalidInputError
from gapflyt.mission.config import MissionConfig
from gapflyt.mission.gap_track import PREDICTION_HORIZON_S, GapTrack, TrackOverlay
from gapflyt.mission.outcome import AcceptedDetection, FrameRecord
from gapflyt.mission.scan_detection import (
    MAX_SCAN_TRAVEL_WINDOWS,
    ScanArrival,
    analyse_scan,
    choose_scan_frames,
    scan_window_frames,
    trim_scan_window,
)
from gapflyt.mission.status import SERVO_PHASES, ExitStatus, MissionPhase
from gapflyt.perception.gapsize import GapSize
from gapflyt.vehicle.camera_mount import CameraFrame, CameraMount
from gapflyt.vehicle.interface import VehicleInterface
from gapflyt.vehicle.state import VehicleState

__all__ = ["GapFlytMission"]

#: Unit direction of the active scan in the world (up and to the right along the X–Z diagonal).
_SCAN_DIRECTION = np.array([1.0, 0.0, 1.0]) / math.sqrt(2.0)
#: The vehicle counts as stopped below this speed when it recovers, m/s.
_STOPPED_SPEED_MPS = 0.05
#: Longest wait for the vehicle to stop before it scans again, seconds.
_RECOVER_TIMEOUT_S = 2.0


class GapFlytMission:
    """The mission's state machine (see the module docstring for how it is driven).

    Parameters
    ----------
    config : MissionConfig
    vehicle : VehicleInterface
        What the flight code knows of the vehicle: control abstraction, mass,
        clearance body and the autopilot's speed-up distance.
    mount : CameraMount
        Intrinsics, extrinsics and frame rate of the camera.
    controller : GapServoControllerTemplate
        The visual servo, for the vehicle's control abstraction.
    record_frames : bool
        Keep every frame with overlays (:attr:`frames`, for the video; costs memory).

    Attributes
    ----------
    command : dict or None
        Command for the vehicle's control abstraction (None before the first :meth:`update`).
    status : ExitStatus or None
        Set when the mission has ended itself (after an abort and its hold).
    phase : MissionPhase
    phase_times : list of (float, MissionPhase)
        When each phase began, seconds.
    scans, redetections : int
    gap_size : GapSize or None
        The last metric estimate.
    detections : list of AcceptedDetection
        Every detection that passed the confidence test, in order.
    scan_positions : list of ndarray (3,)
        Odometry positions of the scan frames.
    frames : list of FrameRecord
    frame_attitude_uncertainty_rad, frame_time_uncertainty_s : float
        How far the next frame's attitude (rad) and capture time (s) may be off; 0, the default, where frames are
        paired exactly (the simulator); a real-time loop that pairs them by arrival sets both per frame
        (:mod:`gapflyt.runtime.perception`). See :meth:`GapTrack.target` and :meth:`GapTrack.hold_height`.
    """

    def __init__(self, config: MissionConfig, vehicle: VehicleInterface, mount: CameraMount,
                 controller: GapServoControllerTemplate, *, record_frames: bool = False):
        for name, value, kind in (("config", config, MissionConfig), ("vehicle", vehicle, VehicleInterface),
                                  ("mount", mount, CameraMount), ("controller", controller, GapServoControllerTemplate)):
            if not isinstance(value, kind):
                raise InvalidInputError(f"{name} must be a {kind.__name__}, got {type(value).__name__}")
        if controller.control_abstraction != vehicle.control_abstraction:
            raise InvalidInputError(f"the controller commands {controller.control_abstraction} but the vehicle "
                                    f"takes {vehicle.control_abstraction}")
        self.config, self.vehicle, self.mount, self.controller = config, vehicle, mount, controller
        self.record_frames = bool(record_frames)
        self.estimate: VehicleState | None = None
        self.command: dict | None = None
        self.status: ExitStatus | None = None
        self.phase = MissionPhase.HOVER
        self.phase_start = 0.0
        self.phase_times: list = [(0.0, MissionPhase.HOVER)]
        self._abort_status: ExitStatus | None = None
        self.scans = self._scan_attempts = self.redetections = 0
        self._scan_frames: list[tuple[CameraFrame, VehicleState]] = []
        self._scan_sign = 1.0
        self._scan_start_position = np.zeros(3)
        #: Travel after which a scan that has not recorded its window counts as failed, metres.
        self.max_scan_travel_m = MAX_SCAN_TRAVEL_WINDOWS * config.scan_frames * config.scan_step_m
        self.scan_arrival = ScanArrival(config, mount.frame_rate_hz, self.max_scan_travel_m)
        self.scan_positions: list = []
        self.track: GapTrack | None = None
        self.gap_size: GapSize | None = None
        self.detections: list[AcceptedDetection] = []
        self._aligned_frames = 0
        self._predicted = False
        self._back_off_start: np.ndarray | None = None
        self._overlay: TrackOverlay | None = None
        self.frames: list[FrameRecord] = []
        self.frame_attitude_uncertainty_rad = 0.0
        self.frame_time_uncertainty_s = 0.0
        # Camera-to-wall distance from which the vehicle reaches the forward
        # speed at the wall, less the drift back while the back-off stops.
        self.run_up_distance_m = (vehicle.speed_up_distance_m(config.forward_speed_mps) + config.run_up_margin_m
                                  + vehicle.speed_up_distance_m(0.0, -config.back_off_speed_mps))

    @property
    def scan_window_frames(self) -> int:
        """Frames a scan records before it is analysed (its reference frame is among them)."""
        return scan_window_frames(self.config, self.mount.frame_rate_hz)

    @property
    def wants_frame(self) -> bool:
        """True when the mission would use a camera frame now."""
        if self.phase is MissionPhase.SCAN:
            return self.estimate.time_s - self.phase_start >= self.config.scan_settle_s
        return self.phase in SERVO_PHASES or (self.record_frames and self.phase is not MissionPhase.HOLD)

    # ------------------------------------------------------------------ ticks
    def update(self, estimate: VehicleState) -> None:
        """Phase logic on the control clock (not tied to frames), with the latest state estimate."""
        self.estimate = estimate
        if self.command is None:
            self.command = self._hover_command()
        t = estimate.time_s - self.phase_start
        if self.phase is MissionPhase.HOVER and t >= self.config.hover_s:
            self._start_scan()
        if self.phase is MissionPhase.SCAN and self._scan_travel_m() > self.max_scan_travel_m:
            self._scan_sign = -self._scan_sign  # too few frames came: back along the diagonal, or give up
            self._scan_again_or_abort()
        if self.phase is MissionPhase.SCAN:
            speed = self.scan_arrival.scan_speed_mps(estimate.time_s)
            self.command = self._velocity_command(self._scan_sign * speed * _SCAN_DIRECTION)
        elif self.phase is MissionPhase.RECOVER:
            self.command = self._hover_command()
            if np.linalg.norm(estimate.velocity) < _STOPPED_SPEED_MPS or t > _RECOVER_TIMEOUT_S:
                self._scan_sign = -self._scan_sign
                self._scan_attempts = 0
                self._start_scan()
        elif self.phase is MissionPhase.HOLD:
            self.command = self._hover_command()
            if t >= self.config.hold_s:
                self.status = self._abort_status

    def on_frame(self, frame: CameraFrame | None, estimate: VehicleState) -> None:
        """Use a camera frame (None: none could be taken) with the state estimate at its time."""
        self.estimate = estimate
        if self.phase is MissionPhase.SCAN:
            if frame is not None:
                self.scan_arrival.frame_arrived(frame.time_s)
                self._scan_frames.append((frame, estimate))
                self.scan_positions.append(estimate.position.copy())
                trim_scan_window(self._scan_frames, self.config)
            if choose_scan_frames(self._scan_frames, self.config, self.mount.frame_rate_hz,
                                  by_odometry=self.scan_arrival.slowed) is not None:
                self._finish_scan()
        elif self.phase in SERVO_PHASES:
            self._servo(frame)
        if self.record_frames and frame is not None:
            self._record(frame)

    # ----------------------------------------------------------------- phases
    def _enter(self, phase: MissionPhase) -> None:
        self.phase = phase
        self.phase_start = self.estimate.time_s
        self.phase_times.append((self.estimate.time_s, phase))
        self.controller.reset()

    def _abort(self, status: ExitStatus) -> None:
        self._abort_status = status
        self.track = None
        self.command = self._hover_command()
        self._enter(MissionPhase.HOLD)

    def _start_scan(self) -> None:
        self.scans += 1
        self._scan_attempts += 1
        self._scan_frames = []
        self._scan_start_position = self.estimate.position.copy()
        self.track = None
        self._enter(MissionPhase.SCAN)
        self.scan_arrival.start_scan(self.phase_start)

    def _velocity_command(self, velocity) -> dict:
        """Fly the world velocity `velocity` (3,), m/s, with the vehicle's control abstraction."""
        if self.vehicle.control_abstraction == "cmd_vel":
            return {"cmd_v": np.asarray(velocity, dtype=float)}
        return velocity_hold_thrust_attitude(self.estimate, velocity, self.vehicle.mass_kg,
                                             max_tilt_deg=self.config.max_tilt_deg)

    def _hover_command(self) -> dict:
        return self._velocity_command(np.zeros(3))

    def _scan_again_or_abort(self) -> None:
        """Another scan while scans are left, else abort."""
        if self._scan_attempts < self.config.max_scans:
            self._start_scan()
        else:
            self._abort(ExitStatus.ABORTED_NO_GAP if self.track is None and self.redetections == 0
                        else ExitStatus.TRACK_LOST)

    def _scan_travel_m(self) -> float:
        """Distance flown since the scan began, metres (odometry)."""
        return float(np.linalg.norm(self.estimate.position - self._scan_start_position))

    def _finish_scan(self) -> None:
        """Detect in the recorded scan; align on the gap, scan again or abort."""
        analysis = analyse_scan(self._scan_frames, self.config, self.mount, self.vehicle.body,
                                by_odometry=self.scan_arrival.slowed)
        # Scan back along the same diagonal next time.
        self._scan_sign = -self._scan_sign
        if analysis.detection is None:
            self._scan_again_or_abort()
            return
        self.detections.append(analysis.detection)
        if analysis.detection.gap_size is not None:
            self.gap_size = analysis.detection.gap_size
        if analysis.track is None:
            self._abort(analysis.failure)
            return
        self.track = analysis.track
        self._enter(MissionPhase.ALIGN)
        self._aligned_frames = 0

    # --------------------------------------------------------------- servoing
    def _servo(self, frame: CameraFrame | None) -> None:
        """Track the gap into `frame` and run the servo for the current phase."""
        cfg = self.config
        target, self._overlay = None, None
        if self.track is not None and frame is not None:
            target, self._overlay = self.track.target(frame, self.estimate, self.frame_attitude_uncertainty_rad)
        elif self.track is not None:
            # A missing frame is missing, not a lost gap: predict the target from the odometry for a while.
            target = self.track.predicted_target(self.estimate)
        # A target predicted by the odometry, for a missing frame or one the tracker restarted on, proves nothing.
        self._predicted = target is not None and (frame is None or self.track.reseeded)
        lost = self.track is None or self.track.lost
        if self.phase is not MissionPhase.TRAVERSE and self.track.camera_distance(self.estimate) < cfg.commit_distance_m:
            self._enter(MissionPhase.TRAVERSE)
        if self.phase is MissionPhase.TRAVERSE:
            # Committed: no room to stop. Servo while the gap is tracked, else fly straight on.
            self._servo_command(frame, None if lost else target, cfg.forward_speed_mps)
        elif lost:
            self._on_track_lost()
        else:
            self._servo_command(frame, target, self._approach_speed(target))

    def _servo_command(self, frame: CameraFrame | None, target: ServoTarget | None, speed_mps: float) -> None:
        observation = Observation(self.estimate.time_s, frame, self.estimate, target)
        self.command = self.controller.update(self.estimate.time_s, observation, speed_mps)

    def _on_track_lost(self) -> None:
        """Stop and re-detect while re-detections are left, else abort."""
        if self.redetections < self.config.max_redetections:
            self.redetections += 1
            self.track = None
            self._enter(MissionPhase.RECOVER)
            self.command = self._hover_command()
        else:
            self._abort(ExitStatus.TRACK_LOST)

    def _approach_speed(self, target: ServoTarget | None) -> float:
        """Forward speed of the ALIGN, BACK_OFF or APPROACH phase this frame, m/s; moves on to the next phase."""
        cfg = self.config
        if self.phase is MissionPhase.ALIGN:
            if self._predicted:
                pass  # a prediction neither proves nor breaks the alignment
            elif target is not None and np.linalg.norm(target.error_m) < cfg.align_tolerance_m:
                self._aligned_frames += 1
            else:
                self._aligned_frames = 0
            timed_out = self.estimate.time_s - self.phase_start > cfg.align_timeout_s
            if self._aligned_frames >= cfg.align_frames or timed_out:
                if self.frame_time_uncertainty_s > 0.0:  # the pitch-overs ahead: see GapTrack.hold_height
                    self.track.hold_height()
                if self._needs_run_up():
                    self._back_off_start = self.estimate.position.copy()
                    self._enter(MissionPhase.BACK_OFF)
                else:
                    self._enter(MissionPhase.APPROACH)
            return 0.0
        measured = target is not None and not self._predicted
        if self.phase is MissionPhase.BACK_OFF:
            # Backing away from the wall is safe on a predicted target too.
            speed = -cfg.back_off_speed_mps if target is not None else 0.0
            if not self._needs_run_up():
                self._enter(MissionPhase.APPROACH)
            return speed
        if measured:
            return cfg.forward_speed_mps
        return self._coast_speed() if target is not None else 0.0

    def _coast_speed(self) -> float:
        """Forward speed on a target predicted by the odometry, m/s: on while the vehicle could still stop, else 0.

        The vehicle flies on only while, should no frame come before the
        prediction expires, it could still stop short of the distance at
        which it commits (the time that can be bridged shrinks with the
        distance to the wall and grows with less speed). The tracker starts
        again from the odometry's prediction when frames come back, so the
        distance flown meanwhile costs it nothing.
        """
        cfg = self.config
        speed = cfg.forward_speed_mps
        left_s = max(0.0, PREDICTION_HORIZON_S - self.track.prediction_age_s(self.estimate))
        stop_m = self.vehicle.speed_up_distance_m(0.0, speed)
        room_m = self.track.camera_distance(self.estimate) - cfg.commit_distance_m
        return speed if room_m > speed * left_s + stop_m else 0.0

    def _needs_run_up(self) -> bool:
        """True while the wall is too close to reach the forward speed and the back-off may go on."""
        if not self.config.run_up or self.track.camera_distance(self.estimate) >= self.run_up_distance_m:
            return False
        if self._back_off_start is None or self.phase is not MissionPhase.BACK_OFF:
            return True
        return float(np.linalg.norm(self.estimate.position - self._back_off_start)) < self.config.max_back_off_m

    def _record(self, frame: CameraFrame) -> None:
        safe = body = contour = None
        if self._overlay is not None:
            safe, body, contour = self._overlay.in_raw_frame()
        self.frames.append(FrameRecord(frame.time_s, frame.image, self.phase, safe, body, contour))
