"""The onboard GapFlyt mission: hover → scan → detect → align → approach → traverse.

``status``          why a mission ended (:class:`ExitStatus`) and its phases (:class:`MissionPhase`)
``config``          :class:`MissionConfig`, every setting of a mission
``state_machine``   :class:`GapFlytMission`, the flight code, driven tick by tick with estimates and frames
``scan_detection``  a recorded scan → detection, metric size and a track
``gap_track``       the tracked gap → servo target
``outcome``         what the mission records (accepted detections, frames for the video)

Nothing here sees ground truth or the simulator: the simulation loop and the
judged result live in :mod:`gapflyt.sim.harness`.
"""

from gapflyt.mission.config import MissionConfig
from gapflyt.mission.outcome import AcceptedDetection, FrameRecord
from gapflyt.mission.state_machine import GapFlytMission
from gapflyt.mission.status import ExitStatus, MissionPhase

__all__ = ["AcceptedDetection", "ExitStatus", "FrameRecord", "GapFlytMission", "MissionConfig", "MissionPhase"]
