"""The loopback Tello: answers the SDK 2.0 text protocol and streams state (and video) like the vehicle.

It enters SDK mode on ``command`` (nothing else is answered before), then
streams its state string to the client's state port (8890, or the one a
``port`` command asked for) and, after ``streamon``, its H.264 video
(rate-controlled at :data:`~gapflyt.hil.video.TELLO_BITRATE_BPS`, a key frame
with SPS and PPS every 15 frames, no B-frames, no way to ask for a key frame). It
answers ``takeoff`` when it hovers and ``land`` when it is down (as the
Tello does), flies the latest ``rc`` sticks (a Tello holds them until the
next), and records every datagram. Commands named in ``refuse`` are
answered ``error``, those in ``silent`` not at all, those in ``mute`` are
carried out but their answer is lost (as a lost datagram loses it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from scipy.spatial.transform import Rotation

from gapflyt._shared.validation import check_integer, check_real
from gapflyt.errors import InvalidInputError
from gapflyt.hil.hooks import DynamicsStep, Renderer
from gapflyt.hil.peer_base import LoopbackPeer, PeerConfig
from gapflyt.hil.video import TELLO_BITRATE_BPS
from gapflyt.links.messages import Z_DOWN_TO_Z_UP
from gapflyt.links.tello_protocol import (
    HEIGHT_UNIT_M,
    SPEED_UNIT_MPS,
    STATE_PORT,
    TELLO_FULL_STICK_SPEED_MPS,
    TELLO_FULL_STICK_YAW_RATE_RADPS,
    VIDEO_PORT,
    format_state,
    parse_rc,
    sticks_to_velocity,
)
from gapflyt.vehicle.state import VehicleState

__all__ = ["TelloPeer", "TelloPeerConfig"]

#: Battery the peer reports, percent.
PEER_BATTERY_PCT = 87


@dataclass(frozen=True)
class TelloPeerConfig:
    """The loopback Tello.

    Parameters
    ----------
    peer : PeerConfig
        Rates, impairment, take-off (a Tello hovers at about 0.8 m after ``takeoff``).
    command_port : int
        Port the peer takes commands on (0: ephemeral).
    full_stick_speed_mps, full_stick_yaw_rate_radps : float
        What ``rc`` 100 flies, m/s and rad/s (> 0).
    refuse, silent : tuple of str
        Command words answered ``error`` / not answered (``"takeoff"``, ``"command"``, ...).
    mute : tuple of str
        Command words carried out whose first answer is lost (a repeat is answered as usual).
    """

    peer: PeerConfig = field(default_factory=lambda: PeerConfig(takeoff_height_m=0.8))
    command_port: int = 0
    full_stick_speed_mps: float = TELLO_FULL_STICK_SPEED_MPS
    full_stick_yaw_rate_radps: float = TELLO_FULL_STICK_YAW_RATE_RADPS
    refuse: tuple[str, ...] = ()
    silent: tuple[str, ...] = ()
    mute: tuple[str, ...] = ()

    def __post_init__(self):
        if not isinstance(self.peer, PeerConfig):
            raise InvalidInputError(f"peer must be a PeerConfig, got {type(self.peer).__name__}")
        check_integer(self.command_port, "command_port", 0)
        for name in ("full_stick_speed_mps", "full_stick_yaw_rate_radps"):
            object.__setattr__(self, name, check_real(getattr(self, name), name, 0.0, low_open=True))
        for name in ("refuse", "silent", "mute"):
            object.__setattr__(self, name, tuple(str(word) for word in getattr(self, name)))


def state_fields(state: VehicleState, flight_time_s: float) -> dict[str, float]:
    """The Tello state string's fields for `state` (see :mod:`gapflyt.links.tello_protocol` for the conventions)."""
    r_down = Z_DOWN_TO_Z_UP @ state.rotation @ Z_DOWN_TO_Z_UP
    yaw, pitch, roll = Rotation.from_matrix(r_down).as_euler("ZYX", degrees=True)
    vg = (Z_DOWN_TO_Z_UP @ state.velocity) / SPEED_UNIT_MPS
    height = state.position[2] / HEIGHT_UNIT_M
    return {"pitch": pitch, "roll": roll, "yaw": yaw, "vgx": vg[0], "vgy": vg[1], "vgz": vg[2], "templ": 60,
            "temph": 62, "tof": max(10.0, height), "h": height, "bat": PEER_BATTERY_PCT, "baro": 10.0,
            "time": flight_time_s, "agx": 0.0, "agy": 0.0, "agz": -1000.0}


class TelloPeer(LoopbackPeer):
    """The loopback Tello (see the module notes)."""

    video_bitrate_bps = TELLO_BITRATE_BPS

    def __init__(self, config: TelloPeerConfig, dynamics: DynamicsStep | None = None,
                 renderer: Renderer | None = None):
        super().__init__(config.peer, dynamics, renderer)
        self.config = config
        self._commands = self.open_socket(config.command_port)
        self._out = self.open_socket()
        self._client_ip: str | None = None
        self._ports = {"state": STATE_PORT, "video": VIDEO_PORT}
        self._streaming_video = False
        self._pending_answers: dict[str, tuple] = {}
        self._muted: set[str] = set()

    @property
    def ports(self) -> dict[str, int]:
        return {"command": self._commands.getsockname()[1]}

    def close(self) -> None:
        super().close()
        self._commands.close()
        self._out.close()

    def _extra_loops(self) -> tuple:
        return (self._command_loop,)

    def _command_loop(self) -> None:
        while not self._stop.is_set():
            received = self._commands.recvfrom(0.1)
            if received is not None:
                self._handle(received[0].decode("ascii", errors="replace").strip(), received[1])

    def _answer(self, text: str, address, word: str = "") -> None:
        if word in self.config.mute and word not in self._muted:
            self._muted.add(word)
            return
        self.send(self._commands, text.encode("ascii"), address)

    def _handle(self, text: str, sender) -> None:
        sticks = parse_rc(text)
        self.record("rc" if sticks is not None else "command", *(sticks or (text,)))
        word = text.split()[0] if text else ""
        if word != "command" and self._client_ip is None:
            return  # not in SDK mode yet
        if sticks is not None:
            c = self.config
            self.set_setpoint(sticks_to_velocity(sticks, c.full_stick_speed_mps, c.full_stick_yaw_rate_radps))
            return
        if word in self.config.silent:
            return
        if word in self.config.refuse:
            self._answer("error", sender)
            return
        with self.lock:
            answer = self._command(word, text.split()[1:], sender)
        if answer is not None:
            self._answer(answer, sender, word)

    def _command(self, word: str, arguments: list[str], sender) -> str | None:
        """The answer to one command (None: it comes later, when the manoeuvre ends)."""
        if word == "command":
            self._client_ip = sender[0]
            return "ok"
        if word == "port" and len(arguments) == 2 and all(a.isdigit() for a in arguments):
            self._ports = {"state": int(arguments[0]), "video": int(arguments[1])}
            return "ok"
        if word in ("streamon", "streamoff"):
            self._streaming_video = word == "streamon"
            return "ok"
        if word == "takeoff" and self.mode in ("idle", "landed"):
            self.mode = "takeoff"
            self._pending_answers["takeoff"] = sender
            return None
        if word == "land" and self.mode in ("takeoff", "hold", "velocity"):
            self.mode = "landing"
            self._pending_answers["landing"] = sender
            return None
        if word == "emergency":
            self.mode = "landed"
            return "ok"
        return "error"

    def on_mode_done(self, mode: str) -> None:
        # A Tello follows rc as soon as it hovers.
        self.mode = "velocity" if mode == "takeoff" else self.mode
        sender = self._pending_answers.pop(mode, None)
        if sender is not None:
            self._answer("ok", sender, mode)

    def send_state(self, state: VehicleState) -> None:
        if self._client_ip is None:
            return
        text = format_state(state_fields(state, math.floor(state.time_s)))
        self.send(self._out, text.encode("ascii"), (self._client_ip, self._ports["state"]))

    def send_video(self, data: bytes) -> None:
        if self._client_ip is not None and self._streaming_video:
            self.send(self.video_socket, data, (self._client_ip, self._ports["video"]))
