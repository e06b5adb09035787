"""MAVLink as the links speak it: pymavlink loading, modes, the velocity set-point and its frames.

Shared by the client (:mod:`gapflyt.links.mavlink`) and the loopback peer
(:mod:`gapflyt.hil.mavlink_peer`).

The links use MAVLink 2 (``ODOMETRY`` has a message id above 255), selected
the way pymavlink selects it: the ``MAVLINK20`` environment variable, set
here before ``pymavlink.mavutil`` loads its dialect.

References
----------
.. [1] MAVLink common message set: ``SET_POSITION_TARGET_LOCAL_NED``,
   ``POSITION_TARGET_TYPEMASK``, ``MAV_CMD_DO_SET_MODE``,
   ``MAV_CMD_COMPONENT_ARM_DISARM``, ``COMMAND_ACK``, ``ODOMETRY``
   (https://mavlink.io/en/messages/common.html).
.. [2] PX4 User Guide, "Offboard Mode": set-points must stream (> 2 Hz)
   before the switch, and the vehicle leaves the mode when they stop.
"""

from __future__ import annotations

import os

import numpy as np

from gapflyt.links.errors import MissingExtraError
from gapflyt.links.messages import Z_DOWN_TO_Z_UP, VelocityCommand, yaw_rotation

__all__ = [
    "ARDUPILOT_COPTER_GUIDED", "AUTOPILOTS", "FORCE_DISARM_MAGIC", "PX4_CUSTOM_MAIN_MODE_OFFBOARD", "SETPOINT_FRAMES",
    "VELOCITY_TYPE_MASK", "command_from_setpoint", "load_mavutil", "setpoint_fields",
]

#: Autopilots the MAVLink link knows how to switch into velocity control.
AUTOPILOTS = ("px4", "ardupilot")
#: PX4's main custom mode "offboard" (``px4_custom_mode.h``).
PX4_CUSTOM_MAIN_MODE_OFFBOARD = 6
#: ArduCopter's mode number of GUIDED.
ARDUPILOT_COPTER_GUIDED = 4
#: ``param2`` of ``MAV_CMD_COMPONENT_ARM_DISARM`` that forces a disarm in flight (both autopilots).
FORCE_DISARM_MAGIC = 21196

#: Frames a velocity set-point can be sent in: the heading-aligned body frame or the local NED frame.
SETPOINT_FRAMES = ("body_offset_ned", "local_ned")
_FRAME_IDS = {"body_offset_ned": 9, "local_ned": 1}  # MAV_FRAME_BODY_OFFSET_NED, MAV_FRAME_LOCAL_NED

#: ``type_mask`` of a velocity-and-yaw-rate set-point: ignore position (1, 2, 4), acceleration
#: (64, 128, 256) and yaw (1024); use vx, vy, vz and the yaw rate.
VELOCITY_TYPE_MASK = 1 | 2 | 4 | 64 | 128 | 256 | 1024


def load_mavutil():
    """``pymavlink.mavutil`` speaking MAVLink 2; :class:`MissingExtraError` naming the extra when absent."""
    os.environ["MAVLINK20"] = "1"
    try:
        from pymavlink import mavutil
    except ImportError as exc:
        raise MissingExtraError("pymavlink", "mavlink") from exc
    if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":
        # Imported before the variable was set: reload the dialect as MAVLink 2.
        mavutil.set_dialect(mavutil.current_dialect)
    return mavutil


def setpoint_fields(command: VelocityCommand, frame: str, yaw_rad: float) -> tuple[int, float, float, float, float]:
    """The frame id and ``(vx, vy, vz, yaw_rate)`` of a ``SET_POSITION_TARGET_LOCAL_NED`` for `command`.

    Parameters
    ----------
    command : VelocityCommand
        Body frame, heading-aligned, z up.
    frame : {"body_offset_ned", "local_ned"}
        The set-point's frame; ``local_ned`` turns the command by the heading `yaw_rad`.
    yaw_rad : float
        Current heading in the z-up odometry frame, rad (used by ``local_ned`` only).

    Returns
    -------
    (int, float, float, float, float)
        MAV_FRAME id, velocity (m/s) in that z-down frame, yaw rate (rad/s, clockwise).
    """
    linear = command.linear if frame == "body_offset_ned" else yaw_rotation(yaw_rad) @ command.linear
    v = Z_DOWN_TO_Z_UP @ linear
    # Adding 0.0 turns the flips' negative zeros into zeros (they read as "-0.000" in dry-run output).
    return _FRAME_IDS[frame], float(v[0]) + 0.0, float(v[1]) + 0.0, float(v[2]) + 0.0, -command.yaw_rate_radps + 0.0


def command_from_setpoint(frame_id: int, velocity_ned, yaw_rate_ned: float, yaw_rad: float) -> VelocityCommand:
    """The body-frame command a ``SET_POSITION_TARGET_LOCAL_NED`` asks for (the peer's side; inverse of the above)."""
    linear = Z_DOWN_TO_Z_UP @ np.asarray(velocity_ned, dtype=float)
    if frame_id == _FRAME_IDS["local_ned"]:
        linear = yaw_rotation(yaw_rad).T @ linear
    return VelocityCommand.from_linear(linear, -float(yaw_rate_ned))
