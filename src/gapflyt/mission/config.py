"""Settings of one GapFlyt mission (GapFlyt Sec. IV: scan, detect, servo, traverse)."""

from __future__ import annotations

from dataclasses import dataclass, field

from gapflyt._shared.validation import check_bool, check_choice, check_instance, check_integer, check_real
from gapflyt.constants import SCAN_STEP_M
from gapflyt.perception.detect import DETECTION_PRESETS, DetectionParams
from gapflyt.vehicle.interface import CONTROL_ABSTRACTIONS

__all__ = ["MissionConfig"]

#: Interval of each real-valued field: (low, high, low_open, high_open); None: unbounded.
_REAL_FIELDS = {
    "forward_speed_mps": (0.0, 10.0, True, False),
    "hover_s": (0.0, None, False, False),
    "scan_speed_mps": (0.0, None, True, False),
    "scan_step_m": (0.0, None, True, False),
    "scan_settle_s": (0.0, None, False, False),
    "min_confidence": (0.0, 1.0, False, False),
    "fit_margin_m": (0.0, None, False, False),
    "align_tolerance_m": (0.0, None, True, False),
    "align_timeout_s": (0.0, None, False, False),
    "back_off_speed_mps": (0.0, None, True, False),
    "run_up_margin_m": (0.0, None, False, False),
    "max_back_off_m": (0.0, None, False, False),
    "commit_distance_m": (0.0, None, True, False),
    "hold_s": (0.0, None, False, False),
    "time_limit_s": (0.0, None, True, False),
    "max_tilt_deg": (0.0, 80.0, True, True),
}

#: Smallest value of each integer field.
_INTEGER_FIELDS = {"scan_frames": 1, "max_scans": 1, "align_frames": 1, "lost_frames": 1, "max_redetections": 0}


@dataclass(frozen=True)
class MissionConfig:
    """Everything a mission depends on besides the scene, the vehicle and the seed.

    The onboard mission's settings only: what the simulator adds (physics
    rate, camera noise, blur, rolling shutter) is
    :class:`gapflyt.sim.settings.SimulationSettings`.

    Attributes
    ----------
    forward_speed_mps : float
        Speed of the approach, m/s, in (0, 10].
    control_abstraction : {"cmd_vel", "cmd_ctatt"}
        Velocity commands (the Bebop's interface) or roll/pitch/thrust (the paper's policy).
    hover_s : float
        Hover before the first scan, seconds (>= 0).
    scan_speed_mps, scan_step_m, scan_frames, scan_settle_s : float, float, int, float
        The active scan: speed along the X–Z diagonal (m/s, > 0), spacing of
        the frames used (m, > 0), N (frames besides the reference, >= 1) and
        the time allowed for the attitude to settle after the start (s, >= 0;
        so that Ω ≈ 0 while recording, Sec. III-A).
    max_scans : int
        Scans per detection before giving up (>= 1).
    min_confidence : float
        Detections below this confidence, in [0, 1], count as failed. The
        confidence is calibrated (:mod:`gapflyt.perception.confidence`): the
        probability that the opening is right, so 0.5 refuses openings that
        are more likely wrong than right.
    fit_margin_m : float
        Clearance required on every side of the vehicle when judging the gap's size, metres (>= 0).
    align_tolerance_m : float
        The approach starts once the wall error is below this for `align_frames` frames, metres (> 0).
    align_frames : int
        Consecutive aligned frames that start the approach (>= 1).
    align_timeout_s : float
        The approach starts anyway after this long, seconds (>= 0).
    run_up : bool
        Back away from the wall, still tracking and servoing, when it is too
        close for the vehicle to reach `forward_speed_mps` before the gap
        (the scan happens at Z_F, often 1.5-3 m, and the tilt limit caps the
        acceleration). Without it a fast approach crosses the wall slower
        than asked.
    back_off_speed_mps : float
        Speed of the back-off, m/s (> 0).
    run_up_margin_m : float
        Distance added to the set-point's speed-up distance for the velocity
        loop's lag, metres (>= 0).
    max_back_off_m : float
        Longest back-off, metres (>= 0; the space behind the vehicle is not mapped).
    commit_distance_m : float
        Camera-to-wall distance below which the vehicle no longer stops, metres (> 0).
    lost_frames : int
        Frames without a fresh safe point that make the track lost (>= 1).
    max_redetections : int
        Times the mission stops and re-detects after losing the track (>= 0).
    hold_s : float
        Hover after an abort before the run ends, seconds (>= 0).
    time_limit_s : float
        Simulated time after which the run ends as TIMEOUT, seconds (> 0).
    max_tilt_deg : float
        Tilt the vehicle's autopilot allows, degrees, in (0, 80).
    detection : DetectionParams
        TS²P's flow, refinement and tuning (the "accurate" preset).

    Raises
    ------
    InvalidInputError
        For any field outside its range, naming the field and the range.
    """

    forward_speed_mps: float = 2.5
    control_abstraction: str = "cmd_vel"
    hover_s: float = 0.3
    scan_speed_mps: float = 0.3
    scan_step_m: float = SCAN_STEP_M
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
    # The vehicle hovers while it detects, so the slower, more accurate flow
    # costs nothing in flight and its better contour gives a better metric size.
    detection: DetectionParams = field(default_factory=lambda: DETECTION_PRESETS["accurate"])

    def __post_init__(self):
        for name, (low, high, low_open, high_open) in _REAL_FIELDS.items():
            check_real(getattr(self, name), name, low, high, low_open=low_open, high_open=high_open)
        for name, minimum in _INTEGER_FIELDS.items():
            check_integer(getattr(self, name), name, minimum)
        check_choice(self.control_abstraction, "control_abstraction", CONTROL_ABSTRACTIONS)
        check_bool(self.run_up, "run_up")
        check_instance(self.detection, "detection", DetectionParams)
