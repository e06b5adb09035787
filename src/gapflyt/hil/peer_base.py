"""What every loopback peer does: fly its vehicle, stream its state and video, record what arrives.

A peer is the vehicle's side of a link, run in its own process on
127.0.0.1 (:mod:`gapflyt.hil.peer_process`). :class:`LoopbackPeer` runs the
physics thread (the flight modes: idle, take-off, hold, velocity following,
landing) through the dynamics hook, streams state and video at their rates,
keeps a record of every command it receives (arrival time on the shared
monotonic clock, kind, values) and takes control requests from the harness
(pause the state stream, mute the link, change its impairment, read the records). Subclasses speak
the protocol.
"""

from __future__ import annotations

import socket
import threading
import time
from dataclasses import dataclass, field

from gapflyt._shared.validation import check_real
from gapflyt.errors import InvalidInputError
from gapflyt.hil.hooks import DynamicsStep, Renderer, first_order_dynamics
from gapflyt.hil.video import H264Encoder, datagrams
from gapflyt.links.messages import HOVER, VelocityCommand
from gapflyt.links.netem import NetemConfig, NetemSocket
from gapflyt.links.video import KEY_FRAME_REQUEST
from gapflyt.vehicle.state import VehicleState

__all__ = ["FLIGHT_MODES", "LoopbackPeer", "PeerConfig"]

#: Flight modes of a peer's vehicle.
FLIGHT_MODES = ("idle", "armed", "takeoff", "hold", "velocity", "landing", "landed")
#: Height below which a landing vehicle counts as down, and the tolerance of a take-off's height, metres.
GROUND_M = 0.02
#: Vertical speed per metre still to climb in a take-off, 1/s.
CLIMB_GAIN_PER_S = 2.0


@dataclass(frozen=True)
class PeerConfig:
    """Rates, link impairment and take-off/landing behaviour of a peer.

    Parameters
    ----------
    host : str
        Loopback address the peer binds and sends to.
    physics_rate_hz, state_rate_hz : float
        Physics steps and state messages per second, Hz (> 0).
    video_rate_hz : float
        Video frames per second, Hz (0: no video).
    netem : NetemConfig
        Impairment of every datagram the peer sends or receives.
    video_netem : NetemConfig or None
        Impairment of the video channel (None: `netem`), to tell the effects of video and control losses apart.
    takeoff_height_m : float
        Height a take-off climbs to when the command does not say, metres (> 0).
    climb_speed_mps : float
        Vertical speed of take-off and landing, m/s (> 0).
    setpoint_timeout_s : float or None
        A velocity set-point older than this is dropped for a hold, seconds
        (PX4's offboard loss); None: the last one holds (a Tello's rc).
    """

    host: str = "127.0.0.1"
    physics_rate_hz: float = 100.0
    state_rate_hz: float = 30.0
    video_rate_hz: float = 0.0
    netem: NetemConfig = field(default_factory=NetemConfig)
    video_netem: NetemConfig | None = None
    takeoff_height_m: float = 1.0
    climb_speed_mps: float = 1.0
    setpoint_timeout_s: float | None = None

    def __post_init__(self):
        for name in ("physics_rate_hz", "state_rate_hz", "takeoff_height_m", "climb_speed_mps"):
            object.__setattr__(self, name, check_real(getattr(self, name), name, 0.0, low_open=True))
        object.__setattr__(self, "video_rate_hz", check_real(self.video_rate_hz, "video_rate_hz", 0.0, 60.0))
        object.__setattr__(self, "setpoint_timeout_s", check_real(self.setpoint_timeout_s, "setpoint_timeout_s", 0.0,
                                                                  low_open=True, allow_none=True))
        for name in ("netem", "video_netem"):
            value = getattr(self, name)
            if not isinstance(value, NetemConfig) and not (name == "video_netem" and value is None):
                raise InvalidInputError(f"{name} must be a NetemConfig, got {type(value).__name__}")


class LoopbackPeer:
    """Base of the peers: physics, state and video streams, records, control (see the module notes).

    Parameters
    ----------
    config : PeerConfig
    dynamics : DynamicsStep, optional
        Default :func:`~gapflyt.hil.hooks.first_order_dynamics`.
    renderer : Renderer, optional
        Needed for video.
    """

    #: The video encoder's rate-controlled budget, bits per second (None: constant quality).
    video_bitrate_bps: int | None = None

    def __init__(self, config: PeerConfig, dynamics: DynamicsStep | None = None, renderer: Renderer | None = None):
        self.peer_config = config
        self._dynamics = dynamics if dynamics is not None else first_order_dynamics()
        self._renderer = renderer
        #: ``report() -> dict`` of the simulated world behind the peer (the ``report`` request), or None.
        self.reporter = None
        self._encoder: H264Encoder | None = None
        self.lock = threading.RLock()
        self.mode = "idle"
        self.state = self._dynamics(HOVER, 0.0)
        self.takeoff_target_m = config.takeoff_height_m
        self._setpoint, self._setpoint_s = HOVER, -float("inf")
        self._records: list[tuple[float, str, tuple]] = []
        self.state_paused = self.muted = False
        self._sockets: list[NetemSocket] = []
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        #: The video channel's socket (its own port, as a Tello's and a companion's streamer have), or None.
        self.video_socket = None
        if config.video_rate_hz > 0 and renderer is not None:
            self.video_socket = self.open_socket(netem=config.video_netem or config.netem)

    # -------------------------------------------------------------- sockets
    def open_socket(self, port: int = 0, netem: NetemConfig | None = None) -> NetemSocket:
        """A UDP socket on the peer's host, behind `netem` (default: the configured impairment)."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind((self.peer_config.host, port))
        wrapped = NetemSocket(sock, netem if netem is not None else self.peer_config.netem)
        self._sockets.append(wrapped)
        return wrapped

    def send(self, sock: NetemSocket, data: bytes, address) -> None:
        """Send unless the link is muted."""
        if not self.muted and address is not None:
            sock.sendto(data, address)

    # -------------------------------------------------------------- lifecycle
    @property
    def ports(self) -> dict[str, int]:
        """The peer's bound ports by role (protocol-specific)."""
        raise NotImplementedError

    def start(self) -> None:
        for target in (self._physics_loop, self._state_loop, *self._extra_loops()):
            thread = threading.Thread(target=target, daemon=True, name=f"peer-{target.__name__}")
            thread.start()
            self._threads.append(thread)
        if self.video_socket is not None:
            for target in (self._video_loop, self._video_request_loop):
                thread = threading.Thread(target=target, daemon=True, name=f"peer-{target.__name__}")
                thread.start()
                self._threads.append(thread)

    def close(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=1.0)
        if self.video_socket is not None:
            self.video_socket.close()

    # ---------------------------------------------------------------- records
    def record(self, kind: str, *values) -> None:
        with self.lock:
            self._records.append((time.monotonic(), kind, tuple(values)))

    def control(self, name: str, **arguments):
        """Answer one request of the harness (runs in the peer process's main thread)."""
        with self.lock:
            if name == "records":
                kinds = arguments.get("kinds")
                return [r for r in self._records if kinds is None or r[1] in kinds]
            if name in ("pause_state", "resume_state"):
                self.state_paused = name == "pause_state"
                return time.monotonic()
            if name in ("mute", "unmute"):
                self.muted = name == "mute"
                return time.monotonic()
            if name == "netem":
                config = arguments["config"]
                if not isinstance(config, NetemConfig):
                    raise InvalidInputError(f"config must be a NetemConfig, got {type(config).__name__}")
                for sock in self._sockets:
                    sock.reconfigure(config)
                return time.monotonic()
            if name == "report":
                if self.reporter is None:
                    raise InvalidInputError("this peer flies no simulated world: it has no report")
                return self.reporter()
            if name == "vehicle":
                s = self.state
                return {"mode": self.mode, "time_s": s.time_s, "position": s.position.tolist(),
                        "velocity": s.velocity.tolist()}
        raise InvalidInputError(f"unknown peer control request {name!r}")

    # ------------------------------------------------------------ flight modes
    def set_setpoint(self, command: VelocityCommand) -> None:
        with self.lock:
            self._setpoint, self._setpoint_s = command, time.monotonic()

    @property
    def setpoint_age_s(self) -> float:
        return time.monotonic() - self._setpoint_s

    def _flight_command(self) -> VelocityCommand | None:
        """The command the vehicle flies in its mode; None: on the ground, nothing moves."""
        height = float(self.state.position[2])
        climb = self.peer_config.climb_speed_mps
        if self.mode == "takeoff":
            error = self.takeoff_target_m - height
            if abs(error) <= GROUND_M:
                self.on_mode_done("takeoff")
                return HOVER
            # Slow down on the way up so that the climb ends at the height, as an autopilot's take-off does.
            return VelocityCommand(vz_mps=max(-climb, min(climb, CLIMB_GAIN_PER_S * error)))
        if self.mode == "landing":
            if height <= GROUND_M:
                self.mode = "landed"
                self.on_mode_done("landing")
                return None
            return VelocityCommand(vz_mps=-climb)
        if self.mode == "velocity":
            timeout = self.peer_config.setpoint_timeout_s
            return HOVER if timeout is not None and self.setpoint_age_s > timeout else self._setpoint
        return HOVER if self.mode == "hold" else None

    def on_mode_done(self, mode: str) -> None:
        """Take-off reached its height (the mode goes to hold) or landing touched down; subclasses answer."""
        if mode == "takeoff":
            self.mode = "hold"

    # ------------------------------------------------------------------ loops
    def _physics_loop(self) -> None:
        dt = 1.0 / self.peer_config.physics_rate_hz
        for _ in self._ticks(self.peer_config.physics_rate_hz):
            with self.lock:
                command = self._flight_command()
                if command is not None:
                    self.state = self._dynamics(command, dt)

    def _state_loop(self) -> None:
        for _ in self._ticks(self.peer_config.state_rate_hz):
            if not self.state_paused:
                self.send_state(self.state)

    def _video_loop(self) -> None:
        for _ in self._ticks(self.peer_config.video_rate_hz):
            state = self.state  # the exposure's state: the frame is stamped with its time
            image = self._renderer(state)
            if self._encoder is None:
                self._encoder = H264Encoder(image.shape[1], image.shape[0], self.peer_config.video_rate_hz,
                                            bitrate_bps=self.video_bitrate_bps)
            data = self._encoder.encode(image)
            if data:
                self.send_frame(data, self._encoder.last_was_key, state)

    def _video_request_loop(self) -> None:
        """Key frame requests from the receiver (gapflyt's framed channel; a Tello's receiver sends none)."""
        while not self._stop.is_set():
            received = self.video_socket.recvfrom(0.1)
            if received is not None and received[0] == KEY_FRAME_REQUEST:
                self.request_key_frame()

    def request_key_frame(self) -> None:
        """A receiver lost video data: the next frame is a key frame."""
        if self._encoder is not None:
            self._encoder.request_key_frame()

    def send_frame(self, data: bytes, key: bool, state: VehicleState) -> None:
        """Send one encoded frame of `state` (default: raw H.264 in Tello-sized datagrams, :meth:`send_video`)."""
        for piece in datagrams(data):
            self.send_video(piece)

    def _ticks(self, rate_hz: float):
        period, next_tick = 1.0 / rate_hz, time.monotonic()
        while not self._stop.is_set():
            yield next_tick
            next_tick += period
            self._stop.wait(max(0.0, next_tick - time.monotonic()))

    # ------------------------------------------------------------ protocol
    def _extra_loops(self) -> tuple:
        """The protocol's receiving loops."""
        return ()

    def send_state(self, state: VehicleState) -> None:
        raise NotImplementedError

    def send_video(self, data: bytes) -> None:
        """Send one video datagram (protocols without video ignore it)."""
