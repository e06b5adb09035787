"""Settings of the real-time loop that are not the mission's: take-off, frame pairing, the end of a flight."""

from __future__ import annotations

from dataclasses import dataclass

from gapflyt._shared.validation import check_bool, check_real

__all__ = ["RuntimeConfig"]


@dataclass(frozen=True)
class RuntimeConfig:
    """How :class:`~gapflyt.runtime.loop.MissionRuntime` flies a mission over a link.

    Parameters
    ----------
    takeoff_height_m : float
        Height of the take-off, metres, in [0.2, 10] (a Tello climbs to its own ~0.8 m).
    video_delay_s : float
        Time from a frame's exposure to its arrival (encoding, link, decoding),
        seconds (>= 0). A frame is paired with the state estimate of this much
        before its arrival; measure it for your vehicle (a Tello's stream lags
        by 0.1-0.2 s).
    command_latency_s : float
        Time from sending a command to the vehicle acting on it (the link's
        one-way latency and the autopilot's), seconds (>= 0). The servo's error
        is predicted to then, from the frame's capture on
        (:class:`~gapflyt.runtime.latency.LatencyCompensatedServo`).
    predict_servo : bool
        Compensate the servo for the frame's age and `command_latency_s` (False: the mission's servo as it is).
    traversed_margin_m : float
        The flight counts as through once the camera is this far beyond the
        tracked wall plane by odometry, metres (> 0).
    after_hover_s : float
        Hover between the end of the mission and the landing, seconds (>= 0).
    time_limit_s : float or None
        Longest mission (after take-off), seconds (> 0); None: the mission config's ``time_limit_s``.
    land : bool
        Land at the end (False: leave the vehicle hovering, for a test stand).
    """

    takeoff_height_m: float = 1.0
    video_delay_s: float = 0.0
    command_latency_s: float = 0.0
    predict_servo: bool = True
    traversed_margin_m: float = 0.5
    after_hover_s: float = 0.5
    time_limit_s: float | None = None
    land: bool = True

    def __post_init__(self):
        object.__setattr__(self, "takeoff_height_m", check_real(self.takeoff_height_m, "takeoff_height_m", 0.2, 10.0))
        object.__setattr__(self, "video_delay_s", check_real(self.video_delay_s, "video_delay_s", 0.0, 5.0))
        object.__setattr__(self, "command_latency_s",
                           check_real(self.command_latency_s, "command_latency_s", 0.0, 5.0))
        object.__setattr__(self, "predict_servo", check_bool(self.predict_servo, "predict_servo"))
        object.__setattr__(self, "traversed_margin_m",
                           check_real(self.traversed_margin_m, "traversed_margin_m", 0.0, low_open=True))
        object.__setattr__(self, "after_hover_s", check_real(self.after_hover_s, "after_hover_s", 0.0))
        object.__setattr__(self, "time_limit_s",
                           check_real(self.time_limit_s, "time_limit_s", 0.0, low_open=True, allow_none=True))
        object.__setattr__(self, "land", check_bool(self.land, "land"))
