"""DJI/Ryze Tello over the SDK 2.0 text protocol: the client side of the link.

Two transports carry the protocol (:mod:`gapflyt.links.tello_protocol`):

* :class:`TelloUdpTransport`, on plain sockets: it binds the address and
  ports it is given (127.0.0.1 and ephemeral ports against the loopback
  peer) and asks the vehicle for non-default ports with ``port``;
* :class:`DjitellopyTransport`, on djitellopy's ``Tello`` (the ``tello``
  extra, installed with ``pip install --no-deps djitellopy``, because it
  pins ``opencv-python`` beside gapflyt's own OpenCV). djitellopy binds its
  fixed ports 8889 and 8890 on every interface, in module-level sockets
  shared by all instances, and polls for answers in 0.1 s steps; it cannot
  run against a loopback peer, so it serves the real vehicle only.

:class:`TelloVehicle` maps body-frame velocities onto ``rc`` stick
percentages with a gain (``stick_gain_pct_per_mps``) and a limit, streams
them, fuses the coarse state string with the sticks it sent
(:class:`~gapflyt.links.tello_state.TelloStateFilter`: attitude, velocity,
height, dead-reckoned x and y), and decodes the video
(:mod:`gapflyt.links.video`).
"""

from __future__ import annotations

import math
import queue
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from gapflyt._shared.validation import check_choice, check_integer, check_real
from gapflyt.errors import InvalidInputError
from gapflyt.links.errors import CommandRefusedError, LinkTimeoutError, MissingExtraError
from gapflyt.links.failsafe import FailsafeConfig
from gapflyt.links.linked_vehicle import LinkedVehicle, StreamConfig, VehicleSpec
from gapflyt.links.messages import VelocityCommand, yaw_rotation
from gapflyt.links.tello_protocol import (
    COMMAND_PORT,
    HEIGHT_UNIT_M,
    STATE_PORT,
    TELLO_ADDRESS,
    TELLO_DIMENSIONS_M,
    TELLO_FULL_STICK_YAW_RATE_RADPS,
    TELLO_MASS_KG,
    VIDEO_PORT,
    format_rc,
    format_state,
    parse_state,
    velocity_to_sticks,
)
from gapflyt.links.tello_state import TelloStateFilter
from gapflyt.links.video import H264UdpReceiver
from gapflyt.vehicle.body import ClearanceEllipsoid

__all__ = ["MEASURED_MAX_ACCELERATION_MPS2", "MEASURED_RESPONSE_TIME_CONSTANT_S", "MEASURED_STICK_GAIN_PCT_PER_MPS", "TELLO_SPEC", "DjitellopyTransport", "TelloConfig", "TelloTransport",
           "TelloUdpTransport", "TelloVehicle"]

#: What the flight code knows of a Tello (the velocity time constant is nominal, to be measured).
TELLO_SPEC = VehicleSpec(mass_kg=TELLO_MASS_KG, body=ClearanceEllipsoid.from_dimensions(*TELLO_DIMENSIONS_M),
                         velocity_time_constant_s=0.3)
#: Stick percent per m/s measured on the loopback Tello (rotorpy Bebop 2 model behind the SDK, 12 deg tilt limit):
#: least-squares slope of backward step responses at 20/40/60/80 % held 3 s (steady 0.600/1.197/1.793/2.382 m/s;
#: 63 % times 0.30/0.50/0.68/0.86 s, tilt-limited), ``gapflyt.bench.hil.measure_stick_gain``, 2026-12-15.
#: A real Tello's gain differs: measure it with the same steps on the vehicle.
MEASURED_STICK_GAIN_PCT_PER_MPS = 33.5
#: Velocity response of the loopback Tello that its state filter predicts with (first order, acceleration capped):
#: least-squares fit to rotorpy step responses of 0.04 to 2.5 m/s and 2.5 -> -1 m/s reversals (12 deg tilt limit,
#: g tan 12 deg = 2.09 m/s^2 less the drag), 2026-12-15. A plain first-order fit (0.3 s) is too slow for a scan's
#: small steps (63 % in 0.15-0.21 s; its dead reckoning then falls 20 % short over a scan's first frames) and far
#: too fast for the approach's large ones. A real Tello's differ: fit them to its step responses.
MEASURED_RESPONSE_TIME_CONSTANT_S = 0.13
MEASURED_MAX_ACCELERATION_MPS2 = 1.8
#: A failsafe or emergency command is sent this many times without waiting for answers.
UNANSWERED_REPEATS = 3
#: Height above which the Tello's state shows it flying, metres: on the ground it reads 0, after ``takeoff`` it
#: hovers at about 0.8 m.
AIRBORNE_HEIGHT_M = 0.3


@dataclass(frozen=True)
class TelloConfig:
    """How to reach a Tello and how to turn velocities into sticks.

    Parameters
    ----------
    address : str
        The Tello's IP address.
    command_port : int
        The Tello's command port.
    local_host : str
        Local address the client binds ("0.0.0.0" for a real Tello, "127.0.0.1" on loopback).
    state_port, video_port : int
        Local ports for the state and video streams (0: ephemeral; ports
        other than 8890 and 11111 are requested with ``port``, which a
        non-EDU Tello may refuse). ``video_port`` None: no video.
    stick_gain_pct_per_mps : float
        Stick percent per m/s (> 0); default: measured on the loopback Tello
        (:data:`MEASURED_STICK_GAIN_PCT_PER_MPS`, the nominal full-stick speed's inverse is 33.3).
    yaw_gain_pct_per_radps : float
        Yaw stick percent per rad/s (> 0).
    stick_limit_pct : int
        Largest stick deflection sent, 1..100.
    response_time_constant_s : float
        Time constant of the vehicle's velocity response that the state
        filter predicts the motion with, seconds (> 0; default measured on the
        loopback Tello, :data:`MEASURED_RESPONSE_TIME_CONSTANT_S`).
    max_acceleration_mps2 : float or None
        Acceleration cap of that response, m/s^2 (> 0; None: none).
    retries : int
        Extra tries of a command that got no answer (>= 0).
    takeoff_timeout_s : float
        Longest wait for the answer to ``takeoff``, which a Tello sends once it hovers, seconds (> 0).
    backend : {"udp", "djitellopy"}
        The transport (see the module notes).
    """

    address: str = TELLO_ADDRESS
    command_port: int = COMMAND_PORT
    local_host: str = "0.0.0.0"
    state_port: int = STATE_PORT
    video_port: int | None = VIDEO_PORT
    stick_gain_pct_per_mps: float = MEASURED_STICK_GAIN_PCT_PER_MPS
    yaw_gain_pct_per_radps: float = 100.0 / TELLO_FULL_STICK_YAW_RATE_RADPS
    stick_limit_pct: int = 100
    response_time_constant_s: float = MEASURED_RESPONSE_TIME_CONSTANT_S
    max_acceleration_mps2: float | None = MEASURED_MAX_ACCELERATION_MPS2
    retries: int = 1
    takeoff_timeout_s: float = 10.0
    backend: str = "udp"

    def __post_init__(self):
        for name in ("address", "local_host"):
            try:
                socket.inet_aton(getattr(self, name))
            except (OSError, TypeError) as exc:
                raise InvalidInputError(f"{name} must be an IPv4 address, got {getattr(self, name)!r}") from exc
        for name in ("command_port", "state_port", "video_port"):
            port = check_integer(getattr(self, name), name, 0, allow_none=name == "video_port")
            if port is not None and port > 65535:
                raise InvalidInputError(f"{name} must be a UDP port in [0, 65535], got {port}")
        object.__setattr__(self, "stick_gain_pct_per_mps",
                           check_real(self.stick_gain_pct_per_mps, "stick_gain_pct_per_mps", 0.0, low_open=True))
        object.__setattr__(self, "yaw_gain_pct_per_radps",
                           check_real(self.yaw_gain_pct_per_radps, "yaw_gain_pct_per_radps", 0.0, low_open=True))
        limit = check_integer(self.stick_limit_pct, "stick_limit_pct", 1)
        if limit > 100:
            raise InvalidInputError(f"stick_limit_pct must be an integer in [1, 100], got {limit}")
        check_integer(self.retries, "retries", 0)
        object.__setattr__(self, "response_time_constant_s", check_real(
            self.response_time_constant_s, "response_time_constant_s", 0.0, low_open=True))
        object.__setattr__(self, "max_acceleration_mps2", check_real(
            self.max_acceleration_mps2, "max_acceleration_mps2", 0.0, low_open=True, allow_none=True))
        object.__setattr__(self, "takeoff_timeout_s",
                           check_real(self.takeoff_timeout_s, "takeoff_timeout_s", 0.0, low_open=True))
        check_choice(self.backend, "backend", ("udp", "djitellopy"))


class TelloTransport(Protocol):
    """What :class:`TelloVehicle` needs from a transport of the text protocol."""

    def open(self, on_state: Callable[[str, float], None], on_frame: Callable[[np.ndarray, float], None]) -> None:
        """Start receiving; `on_state(text, time_s)` and `on_frame(image, time_s)` are called from its threads."""

    def request(self, command: str, timeout_s: float) -> str | None:
        """Send `command` and return the answer, None when none came within `timeout_s`."""

    def send(self, command: str) -> None:
        """Send `command` expecting no answer (``rc``)."""

    def close(self) -> None: ...


class TelloUdpTransport:
    """The text protocol on plain UDP sockets (see the module notes)."""

    def __init__(self, config: TelloConfig):
        self.config = config
        self._remote = (config.address, config.command_port)
        self._command = self._bind(0)
        self._state = self._bind(config.state_port)
        self.state_port = self._state.getsockname()[1]
        self._video: H264UdpReceiver | None = None
        self.video_port: int | None = None
        self._answers: queue.Queue[str] = queue.Queue()
        self._request_lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    def _bind(self, port: int) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind((self.config.local_host, port))
        sock.settimeout(0.1)
        return sock

    def open(self, on_state, on_frame) -> None:
        if self.config.video_port is not None:
            self._video = H264UdpReceiver(self.config.local_host, self.config.video_port, on_frame).start()
            self.video_port = self._video.port
        for target, args in ((self._receive, (self._command, self._answers.put)),
                             (self._receive, (self._state, None, on_state))):
            thread = threading.Thread(target=target, args=args, daemon=True, name="tello-receiver")
            thread.start()
            self._threads.append(thread)

    def _receive(self, sock: socket.socket, on_answer=None, on_state=None) -> None:
        while not self._stop.is_set():
            try:
                data, _ = sock.recvfrom(4096)
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                return
            text = data.decode("ascii", errors="replace")
            if on_state is not None:
                on_state(text, time.monotonic())
            else:
                on_answer(text.strip())

    def request(self, command: str, timeout_s: float) -> str | None:
        with self._request_lock:
            while not self._answers.empty():  # a late answer to an earlier command
                self._answers.get_nowait()
            self.send(command)
            try:
                return self._answers.get(timeout=timeout_s)
            except queue.Empty:
                return None

    def send(self, command: str) -> None:
        try:
            self._command.sendto(command.encode("ascii"), self._remote)
        except OSError:
            pass  # an unreachable peer is the watchdogs' business

    def close(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=1.0)
        if self._video is not None:
            self._video.close()
        self._command.close()
        self._state.close()


class DjitellopyTransport:
    """The text protocol through djitellopy's ``Tello`` (a real vehicle on the default ports).

    Parameters
    ----------
    config : TelloConfig
    tello : object, optional
        A djitellopy ``Tello`` (or a stand-in with its methods); default: ``djitellopy.Tello(config.address)``.
    """

    #: How often djitellopy's state dictionary and frame are polled for news, Hz.
    POLL_RATE_HZ = 200.0

    def __init__(self, config: TelloConfig, tello=None):
        if tello is None:
            try:
                from djitellopy import Tello
            except ImportError as exc:
                raise MissingExtraError("djitellopy", "tello",
                                        "pip install --no-deps 'djitellopy>=2.5' (it pins opencv-python)") from exc
            tello = Tello(config.address)
        self.config = config
        self._tello = tello
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def open(self, on_state, on_frame) -> None:
        frames = None
        if self.config.video_port is not None:
            self._tello.streamon()
            frames = self._tello.get_frame_read()
        self._thread = threading.Thread(target=self._poll, args=(on_state, on_frame, frames), daemon=True,
                                        name="djitellopy-poll")
        self._thread.start()

    def _poll(self, on_state, on_frame, frames) -> None:
        last_state = last_frame = None
        while not self._stop.wait(1.0 / self.POLL_RATE_HZ):
            state = self._tello.get_current_state()
            if state and state is not last_state:  # djitellopy builds a new dict per datagram
                last_state = state
                on_state(format_state(state), time.monotonic())
            frame = None if frames is None else frames.frame
            if frame is not None and frame is not last_frame:
                last_frame = frame
                on_frame(np.asarray(frame), time.monotonic())

    def request(self, command: str, timeout_s: float) -> str | None:
        answer = self._tello.send_command_with_return(command, timeout=timeout_s)
        return None if answer is None or str(answer).startswith("Aborting command") else str(answer).strip()

    def send(self, command: str) -> None:
        self._tello.send_command_without_return(command)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        self._tello.end()


class TelloVehicle(LinkedVehicle):
    """A Tello flown over its SDK 2.0 text protocol (see the module notes).

    Parameters
    ----------
    config : TelloConfig
    stream : StreamConfig
    failsafe : FailsafeConfig
    spec : VehicleSpec
        Default :data:`TELLO_SPEC`.
    dry_run : bool
        Print the commands, send nothing.
    echo : callable, optional
        Receives the dry-run lines.
    transport : TelloTransport, optional
        Default: the one `config.backend` names.
    """

    link_name = "tello"

    def __init__(self, config: TelloConfig | None = None, stream: StreamConfig | None = None,
                 failsafe: FailsafeConfig | None = None, spec: VehicleSpec = TELLO_SPEC, *, dry_run: bool = False,
                 echo=None, transport: TelloTransport | None = None):
        super().__init__(spec, stream, failsafe, dry_run=dry_run, echo=echo)
        self.config = config if config is not None else TelloConfig()
        self._transport = transport
        self._odometry = TelloStateFilter(self.config.response_time_constant_s, self.config.max_acceleration_mps2)
        self._sticks = (0, 0, 0, 0)
        self._first_state = threading.Event()
        self._height_m = 0.0  # the state's height reading

    def _open(self, timeout_s: float) -> None:
        if self._transport is None:
            backend = TelloUdpTransport if self.config.backend == "udp" else DjitellopyTransport
            self._transport = backend(self.config)
        self._transport.open(self._on_state, self.reception.add_frame)
        self._expect_ok("command", timeout_s)
        ports = (getattr(self._transport, "state_port", STATE_PORT), getattr(self._transport, "video_port", None))
        if ports[0] != STATE_PORT or ports[1] not in (None, VIDEO_PORT):
            self._expect_ok(f"port {ports[0]} {ports[1] or VIDEO_PORT}", timeout_s)
        if self.config.video_port is not None and self.config.backend == "udp":
            self._expect_ok("streamon", timeout_s)
        if not self._first_state.wait(timeout_s):
            raise LinkTimeoutError(f"no Tello state arrived within {timeout_s:g} s of the handshake")

    def _close(self) -> None:
        if self._transport is not None:
            self._transport.close()

    def _on_state(self, text: str, received_s: float) -> None:
        fields = parse_state(text)
        if "yaw" not in fields:
            self._note_received(received_s)
            return
        self._height_m = HEIGHT_UNIT_M * fields.get("h", 0.0)
        self._deliver_estimate(self._odometry.update(fields, received_s, self._commanded_odometry_velocity(fields)))
        self._first_state.set()

    def _commanded_odometry_velocity(self, fields: dict[str, float]) -> np.ndarray:
        """The velocity the last sticks sent ask for, in the odometry frame (z up) at the reported heading, m/s."""
        a, b, c, _ = self._sticks
        gain = self.config.stick_gain_pct_per_mps
        body = np.array([b, -a, c], dtype=float) / gain
        return yaw_rotation(-math.radians(fields.get("yaw", 0.0))) @ body

    def _encode_setpoint(self, command: VelocityCommand) -> str:
        c = self.config
        return format_rc(velocity_to_sticks(command, c.stick_gain_pct_per_mps, c.yaw_gain_pct_per_radps,
                                            c.stick_limit_pct))

    def _send_setpoint(self, command: VelocityCommand) -> None:
        c = self.config
        self._sticks = velocity_to_sticks(command, c.stick_gain_pct_per_mps, c.yaw_gain_pct_per_radps,
                                          c.stick_limit_pct)
        self._transport.send(format_rc(self._sticks))

    def _send_action(self, name: str, failsafe: str = "", height_m: float | None = None) -> None:
        timeout = self.stream.command_timeout_s
        if name in ("arm", "enter_velocity_mode"):
            return  # a Tello arms at take-off and always follows rc
        if name == "takeoff":
            # A Tello climbs to its own take-off height (about 0.8 m); height_m is not sent.
            try:
                self._expect_ok("takeoff", self.config.takeoff_timeout_s)
            except (LinkTimeoutError, CommandRefusedError):
                # The answer to a take-off carried out can be lost (UDP); the flying Tello then refuses the repeat
                # with "error". Its state says whether it flies.
                if self._height_m < AIRBORNE_HEIGHT_M:
                    raise
        elif name == "land" and not failsafe:
            self._expect_ok("land", timeout)
        else:  # a failsafe land or an emergency: never wait on a link that may be gone
            for _ in range(UNANSWERED_REPEATS):
                self._transport.send("emergency" if name == "emergency" else "land")

    def _expect_ok(self, command: str, timeout_s: float) -> None:
        for _ in range(1 + self.config.retries):
            answer = self._transport.request(command, timeout_s)
            if answer is None:
                continue
            if answer.lower() != "ok":
                raise CommandRefusedError(f"the Tello refused {command!r}: it answered {answer!r}")
            return
        raise LinkTimeoutError(f"the Tello did not answer {command!r} within {timeout_s:g} s "
                               f"({1 + self.config.retries} tries)")
