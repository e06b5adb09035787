"""Links to real vehicles: the client side of a Tello's and a MAVLink autopilot's link.

``messages``          velocity commands, state estimates, link states, frame conventions
``linked_vehicle``    :class:`LinkedVehicle`: the vehicle interface plus the link (command stream,
                      watchdogs, dry run); the template of the adapters
``tello``             :class:`TelloVehicle`: SDK 2.0 text protocol (own sockets, or djitellopy)
``tello_protocol``    the Tello's ports, state string, ``rc`` sticks and conventions
``mavlink``           :class:`MavlinkVehicle`: PX4 / ArduPilot over MAVLink 2 (pymavlink)
``mavlink_protocol``  MAVLink modes, the velocity set-point and its frames
``failsafe``          stale state → hover, link lost → land, geofence, speed limit, Ctrl-C
``netem``             latency, jitter and loss on every datagram (for loopback tests)
``video``             the H.264 stream over UDP, decoded with PyAV
``kinematics``        a first-order velocity response (dry run, default peer dynamics)
``errors``            refused commands, timeouts, missing extras

Nothing here imports the simulator or the mission; the loopback peers
(:mod:`gapflyt.hil`) are the vehicle's side.
"""

from gapflyt.links.errors import CommandRefusedError, LinkError, LinkTimeoutError, MissingExtraError
from gapflyt.links.failsafe import (
    FailsafeAction,
    FailsafeConfig,
    FailsafeEvent,
    FailsafeReason,
    Geofence,
    land_on_interrupt,
)
from gapflyt.links.linked_vehicle import LinkedVehicle, StreamConfig, VehicleSpec
from gapflyt.links.mavlink import MavlinkConfig, MavlinkVehicle
from gapflyt.links.messages import HOVER, LinkState, StateEstimate, VelocityCommand
from gapflyt.links.netem import NetemConfig, NetemSocket
from gapflyt.links.tello import TELLO_SPEC, TelloConfig, TelloVehicle

__all__ = [
    "HOVER", "TELLO_SPEC", "CommandRefusedError", "FailsafeAction", "FailsafeConfig", "FailsafeEvent",
    "FailsafeReason", "Geofence", "LinkError", "LinkState", "LinkTimeoutError", "LinkedVehicle", "MavlinkConfig",
    "MavlinkVehicle", "MissingExtraError", "NetemConfig", "NetemSocket", "StateEstimate", "StreamConfig",
    "TelloConfig", "TelloVehicle", "VehicleSpec", "VelocityCommand", "land_on_interrupt",
]
