"""Controllers that servo the vehicle onto the tracked gap.

``controller_template``  the interface: observation in, vehicle commands out
``pid``                  a scalar PID with limits
``visual_servo``         PID visual servoing by velocity (Bebop 2) or by roll/thrust (the paper)
"""

from gapflyt.control.controller_template import (
    GapServoControllerTemplate,
    Observation,
    ServoTarget,
    level_axes,
)
from gapflyt.control.pid import PID
from gapflyt.control.visual_servo import (
    VisualServoAttitudePID,
    VisualServoVelocityPID,
    make_visual_servo,
    velocity_hold_thrust_attitude,
)

__all__ = ["GapServoControllerTemplate", "Observation", "PID", "ServoTarget", "VisualServoAttitudePID",
           "VisualServoVelocityPID", "level_axes", "make_visual_servo",
           "velocity_hold_thrust_attitude"]
