"""The loopback autopilot: a PX4 or ArduPilot as seen over MAVLink 2, built from pymavlink's message classes.

It sends its heartbeat (1 Hz) and ``LOCAL_POSITION_NED``, ``ATTITUDE`` and
``ODOMETRY`` (at the state rate) to the client's port, and answers
``COMMAND_LONG`` with ``COMMAND_ACK``: arming, take-off, landing, and the mode
switch: PX4 grants ``OFFBOARD`` only while set-points stream (it rejects the
switch with ``MAV_RESULT_TEMPORARILY_REJECTED`` otherwise) and holds when
they stop for ``setpoint_timeout_s``; ArduPilot grants ``GUIDED``. Commands
whose ids are in ``refuse`` are answered ``MAV_RESULT_DENIED``, those in
``silent`` not at all. Every message received is recorded. The camera's
H.264 stream goes to the client's ``video_port`` on a UDP channel of its own
(MAVLink carries no video).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from scipy.spatial.transform import Rotation

from gapflyt._shared.validation import check_choice, check_integer
from gapflyt.errors import InvalidInputError
from gapflyt.hil.hooks import DynamicsStep, Renderer
from gapflyt.hil.peer_base import LoopbackPeer, PeerConfig
from gapflyt.links.mavlink_protocol import (
    ARDUPILOT_COPTER_GUIDED,
    AUTOPILOTS,
    FORCE_DISARM_MAGIC,
    PX4_CUSTOM_MAIN_MODE_OFFBOARD,
    command_from_setpoint,
    load_mavutil,
)
from gapflyt.links.messages import Z_DOWN_TO_Z_UP
from gapflyt.links.video import frame_datagrams
from gapflyt.vehicle.state import VehicleState

__all__ = ["MavlinkPeer", "MavlinkPeerConfig"]

#: Set-points must have arrived this recently for PX4 to grant OFFBOARD, seconds.
OFFBOARD_SIGNAL_S = 0.5
#: Heartbeat period of the autopilot, seconds.
HEARTBEAT_PERIOD_S = 1.0
# PX4 main modes in the heartbeat's custom_mode (bits 16..23): POSCTL while holding, OFFBOARD.
_PX4_POSCTL, _PX4_AUTO = 3, 4


@dataclass(frozen=True)
class MavlinkPeerConfig:
    """The loopback autopilot.

    Parameters
    ----------
    client_port : int
        Port where the client listens (its ``udpin``), 1..65535.
    autopilot : {"px4", "ardupilot"}
    peer : PeerConfig
        Rates, impairment, take-off; its ``setpoint_timeout_s`` is the
        offboard-loss time (PX4 default here 0.5 s).
    system_id : int
        The autopilot's MAVLink system id (component 1).
    refuse, silent : tuple of int
        ``MAV_CMD`` ids answered DENIED / not answered.
    video_port : int or None
        The client's port for the camera's H.264 stream (a separate UDP
        channel beside MAVLink, as a companion's camera pipeline streams it);
        None: no video.
    """

    client_port: int
    autopilot: str = "px4"
    peer: PeerConfig = field(default_factory=lambda: PeerConfig(setpoint_timeout_s=0.5))
    system_id: int = 1
    refuse: tuple[int, ...] = ()
    silent: tuple[int, ...] = ()
    video_port: int | None = None

    def __post_init__(self):
        for name in ("client_port", "video_port"):
            port = check_integer(getattr(self, name), name, 1, allow_none=name == "video_port")
            if port is not None and port > 65535:
                raise InvalidInputError(f"{name} must be a UDP port in [1, 65535], got {port}")
        check_choice(self.autopilot, "autopilot", AUTOPILOTS)
        if not isinstance(self.peer, PeerConfig):
            raise InvalidInputError(f"peer must be a PeerConfig, got {type(self.peer).__name__}")
        check_integer(self.system_id, "system_id", 1)
        for name in ("refuse", "silent"):
            object.__setattr__(self, name, tuple(check_integer(v, name, 0) for v in getattr(self, name)))


class _DatagramFile:
    """The file pymavlink's ``MAVLink`` object writes to: one datagram per message, to the client."""

    def __init__(self, peer: "MavlinkPeer"):
        self._peer = peer

    def write(self, data: bytes) -> None:
        self._peer.send(self._peer.sock, bytes(data), self._peer.client)


class MavlinkPeer(LoopbackPeer):
    """The loopback autopilot (see the module notes)."""

    def __init__(self, config: MavlinkPeerConfig, dynamics: DynamicsStep | None = None,
                 renderer: Renderer | None = None):
        super().__init__(config.peer, dynamics, renderer)
        self.config = config
        self._m = load_mavutil().mavlink
        self.sock = self.open_socket()
        self.client = (config.peer.host, config.client_port)
        self.mav = self._m.MAVLink(_DatagramFile(self), srcSystem=config.system_id, srcComponent=1)
        self.armed = self._guided = False
        self._custom_main_mode = _PX4_POSCTL
        self._boot_s = self.state.time_s
        self._video_frames = 0
        self._last_result: tuple[int | None, int | None] = (None, None)

    @property
    def ports(self) -> dict[str, int]:
        return {"mavlink": self.sock.getsockname()[1]}

    def close(self) -> None:
        super().close()
        self.sock.close()

    def _extra_loops(self) -> tuple:
        return (self._receive_loop, self._heartbeat_loop)

    def _receive_loop(self) -> None:
        while not self._stop.is_set():
            received = self.sock.recvfrom(0.1)
            if received is None:
                continue
            try:
                messages = self.mav.parse_buffer(received[0]) or []
            except self._m.MAVError:
                continue
            for msg in messages:
                with self.lock:
                    self._handle(msg)

    def _heartbeat_loop(self) -> None:
        for _ in self._ticks(1.0 / HEARTBEAT_PERIOD_S):
            m = self._m
            base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
            px4 = self.config.autopilot == "px4"
            custom = (self._custom_main_mode << 16) if px4 else (ARDUPILOT_COPTER_GUIDED if self.mode == "velocity" else 0)
            self.mav.heartbeat_send(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4 if px4 else m.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                    base, custom, m.MAV_STATE_ACTIVE if self.armed else m.MAV_STATE_STANDBY)

    def _handle(self, msg) -> None:
        kind = msg.get_type()
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            self.record("setpoint", msg.coordinate_frame, msg.vx, msg.vy, msg.vz, msg.yaw_rate, msg.type_mask)
            yaw = math.atan2(self.state.rotation[1, 0], self.state.rotation[0, 0])
            self.set_setpoint(command_from_setpoint(msg.coordinate_frame, (msg.vx, msg.vy, msg.vz), msg.yaw_rate, yaw))
        elif kind == "COMMAND_LONG":
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
            self.record("command_long", msg.command, msg.confirmation, *params)
            if msg.command in self.config.silent:
                return
            if msg.confirmation > 0 and self._last_result[0] == msg.command:
                # A retransmission (its first ACK was lost): the command protocol answers it again, not re-runs it.
                result = self._last_result[1]
            elif msg.command in self.config.refuse:
                result = self._m.MAV_RESULT_DENIED
            else:
                result = self._command(msg.command, params)
            self._last_result = (msg.command, result)
            self.mav.command_ack_send(msg.command, result)
        elif kind == "HEARTBEAT":
            self.record("heartbeat", msg.type, msg.autopilot)

    def _command(self, command: int, params: tuple) -> int:
        """Carry out one COMMAND_LONG; returns its MAV_RESULT."""
        m = self._m
        airborne = self.mode in ("takeoff", "hold", "velocity")
        if command == m.MAV_CMD_COMPONENT_ARM_DISARM:
            if params[0] >= 0.5:
                self.armed = True
                self.mode = self.mode if airborne else "armed"
            elif not airborne or int(params[1]) == FORCE_DISARM_MAGIC:
                self.armed, self.mode = False, "landed" if airborne else "idle"
            else:
                return m.MAV_RESULT_DENIED
            return m.MAV_RESULT_ACCEPTED
        if command == m.MAV_CMD_NAV_TAKEOFF:
            if not self.armed or airborne:
                return m.MAV_RESULT_TEMPORARILY_REJECTED
            height = params[6]
            use_height = self.config.autopilot == "ardupilot" and math.isfinite(height) and height > 0
            self.takeoff_target_m = float(height) if use_height else self.peer_config.takeoff_height_m
            self.mode, self._custom_main_mode = "takeoff", _PX4_AUTO
            return m.MAV_RESULT_ACCEPTED
        if command == m.MAV_CMD_NAV_LAND:
            if not airborne:
                return m.MAV_RESULT_TEMPORARILY_REJECTED
            self.mode, self._custom_main_mode = "landing", _PX4_AUTO
            return m.MAV_RESULT_ACCEPTED
        if command == m.MAV_CMD_DO_SET_MODE:
            return self._set_mode(int(params[1]), airborne)
        return m.MAV_RESULT_UNSUPPORTED

    def _set_mode(self, mode: int, airborne: bool) -> int:
        m = self._m
        if self.config.autopilot == "px4":
            if mode != PX4_CUSTOM_MAIN_MODE_OFFBOARD:
                return m.MAV_RESULT_UNSUPPORTED
            if self.setpoint_age_s > OFFBOARD_SIGNAL_S:
                return m.MAV_RESULT_TEMPORARILY_REJECTED  # PX4 wants the set-points streaming first
            self._custom_main_mode = PX4_CUSTOM_MAIN_MODE_OFFBOARD
            self.mode = "velocity" if airborne else self.mode
            return m.MAV_RESULT_ACCEPTED
        if mode != ARDUPILOT_COPTER_GUIDED:
            return m.MAV_RESULT_UNSUPPORTED
        self._guided = True
        self.mode = "velocity" if airborne else self.mode
        return m.MAV_RESULT_ACCEPTED

    def on_mode_done(self, mode: str) -> None:
        if mode == "takeoff":
            guided = self.config.autopilot == "ardupilot" and self._guided
            self.mode = "velocity" if guided else "hold"
            self._custom_main_mode = _PX4_POSCTL
        elif mode == "landing":
            self.armed = False

    def send_video(self, data: bytes) -> None:
        if self.config.video_port is not None:
            self.send(self.video_socket, data, (self.config.peer.host, self.config.video_port))

    def send_frame(self, data: bytes, key: bool, state: VehicleState) -> None:
        """The frame on gapflyt's framed video channel, stamped with its capture time on the boot clock."""
        self._video_frames += 1
        for piece in frame_datagrams(data, self._video_frames, key, state.time_s - self._boot_s):
            self.send_video(piece)

    def send_state(self, state: VehicleState) -> None:
        m = self.mav
        boot_ms = int((state.time_s - self._boot_s) * 1000.0) & 0xFFFFFFFF
        p, v = Z_DOWN_TO_Z_UP @ state.position, Z_DOWN_TO_Z_UP @ state.velocity
        r_ned = Z_DOWN_TO_Z_UP @ state.rotation @ Z_DOWN_TO_Z_UP
        yaw, pitch, roll = Rotation.from_matrix(r_ned).as_euler("ZYX")
        rates = Z_DOWN_TO_Z_UP @ state.body_rates
        m.local_position_ned_send(boot_ms, *p, *v)
        m.attitude_send(boot_ms, roll, pitch, yaw, *rates)
        x, y, z, w = Rotation.from_matrix(r_ned).as_quat()
        v_body = r_ned.T @ v
        nan21 = [math.nan] * 21
        m.odometry_send(boot_ms * 1000, self._m.MAV_FRAME_LOCAL_NED, self._m.MAV_FRAME_BODY_FRD, *p, [w, x, y, z],
                        *v_body, *rates, nan21, nan21, 0, 0, 100)
