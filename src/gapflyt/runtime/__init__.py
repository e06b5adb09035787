"""The real-time loop: the unchanged onboard mission flown over a vehicle link, at wall-clock speed.

``config``  :class:`RuntimeConfig`: take-off, the frame pairing, when a flight counts as done
``frames``  the mission frame (heading at the start along +y) and the estimate history frames are paired with
``loop``    :class:`MissionRuntime`: read the state, feed frames and estimates to the mission, send its
            commands, watch the failsafes; :class:`RuntimeResult`; :func:`failsafe_status`

It runs onboard (on the companion computer or the laptop that talks to the
vehicle): it imports the mission and the links, never the simulator.
"""

from gapflyt.runtime.config import RuntimeConfig
from gapflyt.runtime.frames import EstimateHistory, MissionFrame
from gapflyt.runtime.loop import FAILSAFE_STATUS, MissionRuntime, RuntimeResult, failsafe_status

__all__ = ["FAILSAFE_STATUS", "EstimateHistory", "MissionFrame", "MissionRuntime", "RuntimeConfig", "RuntimeResult",
           "failsafe_status"]
