"""The GapFlyt mission: hover → scan → detect → align → approach → traverse."""

from gapflyt.mission.mission import (
    ExitStatus,
    MissionConfig,
    MissionPhase,
    MissionResult,
    fly_mission,
)

__all__ = ["ExitStatus", "MissionConfig", "MissionPhase", "MissionResult", "fly_mission"]
