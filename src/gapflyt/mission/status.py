"""Why a mission ended, and the stages it goes through (GapFlyt Sec. IV, Fig. 2)."""

from __future__ import annotations

import enum

__all__ = ["ExitStatus", "MissionPhase"]


class ExitStatus(enum.Enum):
    """Why a mission ended (after rotorpy's ``ExitStatus``); the value says it in words.

    The onboard mission ends itself with the aborts (ABORTED_NO_GAP,
    GAP_TOO_SMALL, TRACK_LOST); the real-time loop over a vehicle link
    (:mod:`gapflyt.runtime`) ends with TRAVERSED or a failsafe's status; the
    others are a simulation harness's verdicts (the judge, the clock, the dynamics).
    """

    PASSED_THROUGH_GAP = "passed through the gap"
    COLLIDED_WITH_WALL = "collided with the foreground wall"
    REACHED_BACKGROUND = "reached the background wall"
    ABORTED_NO_GAP = "aborted: no gap detected in any scan; hovering"
    GAP_TOO_SMALL = "refused: the gap is too small for the vehicle; hovering"
    TRACK_LOST = "aborted: the gap was lost and not found again; hovering"
    TIMEOUT = "timeout: the mission's time limit was reached"
    OUT_OF_CONTROL = "failure: the vehicle's state became invalid"
    # The real-time loop over a vehicle link (gapflyt.runtime): its own end and the failsafes'.
    TRAVERSED = "flew past the wall plane by its own odometry, then hovered and landed"
    STATE_STALE_HOVER = "failsafe: no state estimate for the stale-state limit; stopped, hovered, then landed"
    LINK_LOST_LANDED = "failsafe: nothing heard from the vehicle for the link-lost limit; landed"
    GEOFENCE_LANDED = "failsafe: the vehicle left the geofence; landed"
    INTERRUPTED_LANDED = "interrupted by the user (Ctrl-C); hovered, then landed"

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


#: Phases in which every frame is tracked and the servo runs.
SERVO_PHASES = (MissionPhase.ALIGN, MissionPhase.BACK_OFF, MissionPhase.APPROACH, MissionPhase.TRAVERSE)
