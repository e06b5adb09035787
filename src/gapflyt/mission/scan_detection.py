"""From the frames of an active scan to a detected, measured and tracked gap (GapFlyt Sec. III-A, III-B)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gapflyt.control.controller_template import level_axes
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.derotation import derotate
from gapflyt.mission.config import MissionConfig
from gapflyt.mission.gap_track import RESEED_AFTER_PERIODS, GapTrack
from gapflyt.mission.outcome import AcceptedDetection
from gapflyt.mission.status import ExitStatus
from gapflyt.perception.detect import Detection, detect_gap
from gapflyt.perception.gapsize import GapSize, metric_gap_size, scan_translations, wall_depth_from_scan
from gapflyt.track.tracker import GapTracker
from gapflyt.vehicle.body import ClearanceEllipsoid
from gapflyt.vehicle.camera_mount import CameraFrame, CameraMount
from gapflyt.vehicle.state import VehicleState

__all__ = ["MAX_SCAN_SPAN_WINDOWS", "MAX_SCAN_TRAVEL_WINDOWS", "MISSING_FRAME_PERIODS", "ScanAnalysis", "ScanArrival", "choose_scan_frames", "scan_spacing",
           "scan_window_frames", "trim_scan_window", "analyse_scan"]

#: Longest travel that the frames of one scan window may span, in windows' travel (``scan_frames * scan_step_m``).
#: Frames go missing in runs (a raw H.264 stream loses every frame up to its next key frame), so a window of a
#: set number of frames can stretch over far more travel than the scan means: the flow from the reference to
#: its outer frames then grows beyond what TS²P measures right, and the wall's depth from that flow with it
#: (a 0.66 m window gave 6.2 m for a wall at 1.9 m, and the approach flew into it). Older frames are dropped.
MAX_SCAN_SPAN_WINDOWS = 2.0
#: Time between two recorded frames, in frame periods, beyond which a frame in between went missing
#: (:func:`choose_scan_frames` then spaces the scan's frames by odometry).
MISSING_FRAME_PERIODS = 1.5
#: Longest travel of one scan before it counts as failed (too few frames came), in windows' travel.
MAX_SCAN_TRAVEL_WINDOWS = 6.0


@dataclass(frozen=True, eq=False)
class ScanAnalysis:
    """What one scan gave.

    Attributes
    ----------
    detection : AcceptedDetection or None
        None when TS²P found no opening with enough confidence (scan again).
    track : GapTrack or None
        The gap to servo on; None when there is none.
    failure : ExitStatus or None
        Why an accepted detection gave no track (the mission aborts with it).
    """

    detection: AcceptedDetection | None
    track: GapTrack | None = None
    failure: ExitStatus | None = None


class ScanArrival:
    """How many of the camera's frames arrive in the scans, for a scan speed that keeps the travel per frame.

    A raw H.264 stream that loses a datagram loses every frame up to its
    next key frame, so frames come in bursts and a scan at the dense speed
    flies past its window before enough of them came. Once a run of more
    than ``RESEED_AFTER_PERIODS`` frame periods went without a frame (between
    frames, or since the last one), the scan flies at its speed times the
    fraction of frames that arrived since it began recording, so that the
    travel per frame that arrives stays the dense scan's; a stream that loses
    none (MAVLink, the simulator) keeps the full speed. The fraction is
    carried over to the next scan (its settling records no frames).

    Parameters
    ----------
    config : MissionConfig
    frame_rate_hz : float
        The camera's frame rate, Hz.
    max_scan_travel_m : float
        Longest travel of one scan, metres.

    Attributes
    ----------
    fraction : float
        Fraction of the frames that arrived, in (0, 1]; 1.0 until a run went missing.
    """

    def __init__(self, config: MissionConfig, frame_rate_hz: float, max_scan_travel_m: float):
        self.config, self.frame_rate_hz = config, float(frame_rate_hz)
        self.fraction = 1.0
        # Slowest scan: max_scans scans of the longest travel still fit in the mission's time.
        self.min_fraction = min(1.0, config.max_scans * max_scan_travel_m / (config.time_limit_s * config.scan_speed_mps))
        self.start_scan(0.0)

    @property
    def slowed(self) -> bool:
        """True when the scan flies slower than its set speed (its frames are then spaced by odometry)."""
        return self.fraction < 1.0

    def start_scan(self, phase_start_s: float) -> None:
        """A scan begins at `phase_start_s` (s); it records once settled."""
        self._recording_start_s = phase_start_s + self.config.scan_settle_s
        self._received = 0
        self._last_s = self._recording_start_s
        self._sparse = False

    def frame_arrived(self, time_s: float) -> None:
        """Count a scan frame that arrived at `time_s`, seconds."""
        self._note_gap(time_s)
        self._received += 1
        self._last_s = time_s

    def scan_speed_mps(self, now_s: float) -> float:
        """Speed of the scan at `now_s` (s), m/s: its set speed times the arrival fraction (no less than the slowest)."""
        recorded_s = now_s - self._recording_start_s
        if recorded_s > 0.0:
            self._note_gap(now_s)
            if self._sparse:
                self.fraction = min(1.0, max(1, self._received) / (recorded_s * self.frame_rate_hz))
        return self.config.scan_speed_mps * max(self.min_fraction, self.fraction)

    def _note_gap(self, time_s: float) -> None:
        if time_s - self._last_s > RESEED_AFTER_PERIODS / self.frame_rate_hz:
            self._sparse = True


def scan_spacing(config: MissionConfig, frame_rate_hz: float) -> int:
    """Frames between the scan frames used: `scan_step_m` apart at `scan_speed_mps` (at least 1)."""
    return max(1, round(config.scan_step_m * frame_rate_hz / config.scan_speed_mps))


def scan_window_frames(config: MissionConfig, frame_rate_hz: float) -> int:
    """Frames a scan records before it is analysed: N spaced frames besides the reference."""
    return config.scan_frames * scan_spacing(config, frame_rate_hz) + 1


def trim_scan_window(frames: list[tuple[CameraFrame, VehicleState]], config: MissionConfig) -> None:
    """Drop the oldest of the recorded scan `frames` (in place) until they span at most :data:`MAX_SCAN_SPAN_WINDOWS`."""
    limit_m = MAX_SCAN_SPAN_WINDOWS * config.scan_frames * config.scan_step_m
    while len(frames) > 1 and float(np.linalg.norm(frames[-1][1].position - frames[0][1].position)) > limit_m:
        del frames[0]


def choose_scan_frames(frames: list[tuple[CameraFrame, VehicleState]], config: MissionConfig,
                       frame_rate_hz: float, *, by_odometry: bool = False) -> list[tuple[CameraFrame, VehicleState]] | None:
    """The ``scan_frames + 1`` frames of a recorded scan that TS²P is run on, or None while there are not enough.

    Frames that came one per period are taken every :func:`scan_spacing`
    frames once :func:`scan_window_frames` are there. Where frames went
    missing (a gap longer than one and a half periods), the spacing is by
    odometry instead: each frame taken is the first at least `scan_step_m`
    from the last taken, so that a run of missing frames neither crowds the
    frames taken nor waits for a window of frames that may not come.

    Parameters
    ----------
    frames : list of (CameraFrame, VehicleState)
        The scan's frames so far, in order, with the odometry at each.
    config : MissionConfig
    frame_rate_hz : float
        The camera's frame rate, Hz.
    by_odometry : bool
        Space the frames by odometry even where they came one per period:
        a scan slowed for a sparse stream (:class:`ScanArrival`) flies less
        than `scan_step_m` between every :func:`scan_spacing` frames.

    Returns
    -------
    list of (CameraFrame, VehicleState) or None
    """
    n = config.scan_frames + 1
    times = [f.time_s for f, _ in frames]
    if not by_odometry and all(b - a <= MISSING_FRAME_PERIODS / frame_rate_hz for a, b in zip(times, times[1:])):
        if len(frames) < scan_window_frames(config, frame_rate_hz):
            return None
        return frames[::scan_spacing(config, frame_rate_hz)][:n]
    chosen = [frames[0]]
    for frame in frames[1:]:
        if float(np.linalg.norm(frame[1].position - chosen[-1][1].position)) >= config.scan_step_m:
            chosen.append(frame)
            if len(chosen) == n:
                return chosen
    return None


def analyse_scan(frames: list[tuple[CameraFrame, VehicleState]], config: MissionConfig, mount: CameraMount,
                 body: ClearanceEllipsoid, *, by_odometry: bool = False) -> ScanAnalysis:
    """Detect the gap in a recorded scan, measure it and start tracking it.

    Parameters
    ----------
    frames : list of (CameraFrame, VehicleState)
        The scan's frames with the odometry at each, enough for
        :func:`choose_scan_frames`.
    config : MissionConfig
    mount : CameraMount
    body : ClearanceEllipsoid
        The vehicle's clearance body, for the fit test.
    by_odometry : bool
        Passed on to :func:`choose_scan_frames`.

    Returns
    -------
    ScanAnalysis
    """
    chosen = choose_scan_frames(frames, config, mount.frame_rate_hz, by_odometry=by_odometry)
    if chosen is None:
        raise InvalidInputError(f"the {len(frames)} scan frames hold no {config.scan_frames + 1} frames "
                                f"{config.scan_step_m:g} m apart")
    ref_i = len(chosen) // 2
    ref_frame, ref_state = chosen[ref_i]
    others = [c for i, c in enumerate(chosen) if i != ref_i]
    det = _detect(ref_frame, ref_state, others, config, mount)
    if det is None or not det.found or det.confidence < config.min_confidence:
        return ScanAnalysis(None)
    ref_pose = mount.pose_of(ref_state)
    # Odometry poses of the camera (in the simulator the true state stands in for the Bebop's estimate).
    translations = scan_translations(ref_pose, [mount.pose_of(s) for _, s in others])
    try:
        depth = wall_depth_from_scan(det.mean_flow_magnitude, det.opening, translations, mount.camera)
        size = metric_gap_size(det.opening, depth, mount.camera, body, config.fit_margin_m)
    except InvalidInputError:
        return ScanAnalysis(AcceptedDetection(ref_frame.index, det.opening, None, det.xi), failure=ExitStatus.ABORTED_NO_GAP)
    accepted = AcceptedDetection(ref_frame.index, det.opening, size, det.xi)
    if not size.fits:
        return ScanAnalysis(accepted, failure=ExitStatus.GAP_TOO_SMALL)
    track = _start_track(ref_frame, ref_state, det, depth, size, config, mount)
    if track is None:
        return ScanAnalysis(accepted, failure=ExitStatus.ABORTED_NO_GAP)
    track.catch_up(frames, ref_frame.index)
    return ScanAnalysis(accepted, track)


def _detect(ref_frame: CameraFrame, ref_state: VehicleState, others: list[tuple[CameraFrame, VehicleState]],
            config: MissionConfig, mount: CameraMount) -> Detection | None:
    """TS²P on the derotated scan; None when it refuses the frames."""
    # TS²P wants a scan without rotation (Ω ≈ 0); what rotation the
    # autopilot leaves (a few tenths of a degree, i.e. pixels of flow, as
    # the attitude settles) the IMU removes: every scan frame is warped to
    # the reference frame's attitude.
    ref_rotation = mount.pose_of(ref_state).rotation
    scan_images = [derotate(f.image, mount.camera, mount.pose_of(s).rotation, ref_rotation)[0] for f, s in others]
    try:
        return detect_gap(ref_frame.image, scan_images, params=config.detection, max_workers=1)
    except InvalidInputError:
        return None


def _start_track(ref_frame: CameraFrame, ref_state: VehicleState, det: Detection, depth_m: float, size: GapSize,
                 config: MissionConfig, mount: CameraMount) -> GapTrack | None:
    """Tracker on the reference frame and the wall geometry; None when the tracker refuses the opening."""
    try:
        tracker = GapTracker(ref_frame.image, det.opening, fps=mount.frame_rate_hz)
    except InvalidInputError:
        return None
    ref_pose = mount.pose_of(ref_state)
    # The wall is taken to face the vehicle's heading (fronto-parallel, as in the paper).
    heading = level_axes(ref_state)[0]
    return GapTrack(tracker, mount, wall_point=ref_pose.position + depth_m * ref_pose.rotation[:, 2],
                    wall_normal=heading, reference_rotation=ref_pose.rotation, best_point_px=size.fit_center_px,
                    lost_frames=config.lost_frames,
                    room_m=(size.width_m / 2.0, size.height_m / 2.0))
