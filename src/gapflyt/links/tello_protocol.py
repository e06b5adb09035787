"""The Tello SDK 2.0 text protocol: ports, the state string, the ``rc`` command, and the Tello's frames.

Shared by the client (:mod:`gapflyt.links.tello`) and the loopback peer
(:mod:`gapflyt.hil.tello_peer`), so both speak the same conventions.

Conventions
-----------
The SDK documents the state string's fields but not all their units or
axes; these are the ones users have measured and that this module assumes:

* ``pitch``, ``roll``, ``yaw``: degrees, aircraft convention (z down, yaw
  clockwise seen from above, relative to the heading at power-on);
* ``vgx``, ``vgy``, ``vgz``: speeds in decimetres per second (a reading of 7
  while flying 0.5 m/s, DJITelloPy issue #96), along the same z-down frame
  (x along the zero-yaw heading, y to its right, z down);
* ``h``: height above the take-off point, cm; ``tof``: range to the floor,
  cm; ``baro``: metres; ``bat``: percent; ``time``: motor-on time, s.

They are turned into gapflyt's z-up frames (:mod:`gapflyt.links.messages`)
by flipping y and z. Check them on a real vehicle before trusting its
dead-reckoned position.

The ``rc a b c d`` command takes stick percentages in -100..100: ``a``
right, ``b`` forward, ``c`` up, ``d`` yaw clockwise.

References
----------
.. [1] Ryze Tech, "Tello SDK 2.0 User Guide", 2018 (commands, the state
   string, ports 8889/8890/11111, ``port info video``).
"""

from __future__ import annotations

import math

from gapflyt.links.messages import VelocityCommand, aircraft_rotation

__all__ = [
    "COMMAND_PORT", "STATE_PORT", "TELLO_ADDRESS", "TELLO_DIMENSIONS_M", "TELLO_FULL_STICK_SPEED_MPS",
    "TELLO_FULL_STICK_YAW_RATE_RADPS", "TELLO_MASS_KG", "VIDEO_PORT", "format_rc",
    "format_state", "parse_rc", "parse_state", "sticks_to_velocity", "tello_rotation", "velocity_to_sticks",
]

#: The Tello's address on its own Wi-Fi network.
TELLO_ADDRESS = "192.168.10.1"
#: Port of the Tello that takes commands and answers them.
COMMAND_PORT = 8889
#: Port of the client where the Tello sends its state string.
STATE_PORT = 8890
#: Port of the client where the Tello sends its H.264 video.
VIDEO_PORT = 11111

#: Unit of ``vgx``, ``vgy``, ``vgz``: decimetres per second, in m/s.
SPEED_UNIT_MPS = 0.1
#: Unit of ``h`` and ``tof``: centimetres, in metres.
HEIGHT_UNIT_M = 0.01

#: Flying mass of a Tello with its battery, kg (Ryze specification: about 80 g).
TELLO_MASS_KG = 0.080
#: Length, width, height with the propeller guards, metres (Ryze specification: 98 x 92.5 x 41 mm).
TELLO_DIMENSIONS_M = (0.098, 0.0925, 0.041)
#: Speed at full stick (``rc`` 100), m/s. A nominal value until it is measured
#: (on the sim peer, then on a Tello); the peer flies it and the adapter's
#: default gain inverts it.
TELLO_FULL_STICK_SPEED_MPS = 3.0
#: Yaw rate at full yaw stick, rad/s (nominal, as above).
TELLO_FULL_STICK_YAW_RATE_RADPS = math.radians(100.0)

#: Fields of the state string that are integers; the rest are decimals.
_INTEGER_FIELDS = ("mid", "x", "y", "z", "pitch", "roll", "yaw", "vgx", "vgy", "vgz", "templ", "temph", "tof", "h",
                   "bat", "time")
#: Order of the fields in the state string of SDK 2.0 (non-EDU).
STATE_FIELDS = ("pitch", "roll", "yaw", "vgx", "vgy", "vgz", "templ", "temph", "tof", "h", "bat", "baro", "time",
                "agx", "agy", "agz")


def parse_state(text: str) -> dict[str, float]:
    """Parse a state string (``pitch:0;roll:0;...;\\r\\n``) into ``{field: number}``.

    Fields that do not parse (and the EDU's ``mpry`` triple) are skipped, so
    a firmware that adds fields still parses.
    """
    fields = {}
    for item in text.strip().split(";"):
        key, sep, value = item.partition(":")
        if not sep or "," in value:
            continue
        try:
            fields[key.strip()] = float(value)
        except ValueError:
            continue
    return fields


def format_state(fields: dict[str, float]) -> str:
    """The state string of `fields`, in the SDK's field order, integers where the SDK sends integers."""
    parts = []
    for key in STATE_FIELDS:
        if key in fields:
            value = fields[key]
            parts.append(f"{key}:{int(round(value))}" if key in _INTEGER_FIELDS else f"{key}:{value:.2f}")
    return ";".join(parts) + ";\r\n"


def tello_rotation(pitch_deg: float, roll_deg: float, yaw_deg: float):
    """Body-to-odometry rotation in gapflyt's z-up frames from the Tello's attitude, shape (3, 3).

    The Tello's attitude is in the aircraft convention (see :func:`~gapflyt.links.messages.aircraft_rotation`).
    """
    return aircraft_rotation(math.radians(roll_deg), math.radians(pitch_deg), math.radians(yaw_deg))


def velocity_to_sticks(command: VelocityCommand, gain_pct_per_mps: float, yaw_gain_pct_per_radps: float,
                       limit_pct: int) -> tuple[int, int, int, int]:
    """Stick percentages ``(a, b, c, d)`` of the ``rc`` command for a body-frame velocity command.

    Parameters
    ----------
    command : VelocityCommand
        x forward, y left, z up (m/s); yaw rate counter-clockwise (rad/s).
    gain_pct_per_mps, yaw_gain_pct_per_radps : float
        Stick percent per m/s and per rad/s.
    limit_pct : int
        Largest stick deflection sent, percent (<= 100).

    Returns
    -------
    (int, int, int, int)
        Right, forward, up, clockwise-yaw percentages, each in ``[-limit_pct, limit_pct]``.
    """
    raw = (-gain_pct_per_mps * command.vy_mps, gain_pct_per_mps * command.vx_mps,
           gain_pct_per_mps * command.vz_mps, -yaw_gain_pct_per_radps * command.yaw_rate_radps)
    return tuple(int(max(-limit_pct, min(limit_pct, round(v)))) for v in raw)


def sticks_to_velocity(sticks: tuple[int, int, int, int], full_stick_speed_mps: float,
                       full_stick_yaw_rate_radps: float) -> VelocityCommand:
    """The body-frame velocity a Tello flies for stick percentages ``(a, b, c, d)`` (the peer's side)."""
    a, b, c, d = (max(-100, min(100, int(v))) / 100.0 for v in sticks)
    return VelocityCommand(b * full_stick_speed_mps, -a * full_stick_speed_mps, c * full_stick_speed_mps,
                           -d * full_stick_yaw_rate_radps)


def format_rc(sticks: tuple[int, int, int, int]) -> str:
    """``rc a b c d``."""
    return "rc " + " ".join(str(int(v)) for v in sticks)


def parse_rc(text: str) -> tuple[int, int, int, int] | None:
    """The four stick values of an ``rc`` command, or None when `text` is not one."""
    parts = text.split()
    if len(parts) != 5 or parts[0] != "rc":
        return None
    try:
        return tuple(int(v) for v in parts[1:])
    except ValueError:
        return None
