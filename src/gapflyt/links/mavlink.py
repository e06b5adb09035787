"""A PX4 or ArduPilot autopilot over MAVLink 2 (pymavlink): the client side of the link.

It sends a heartbeat at 1 Hz and streams velocity set-points
(``SET_POSITION_TARGET_LOCAL_NED``, velocity and yaw rate only, in the
heading-aligned body frame ``MAV_FRAME_BODY_OFFSET_NED`` or in local NED),
switches the autopilot into its velocity-following mode (PX4: ``OFFBOARD``
through ``MAV_CMD_DO_SET_MODE`` once set-points have streamed for
``offboard_preroll_s``; ArduPilot: ``GUIDED``), arms
(``MAV_CMD_COMPONENT_ARM_DISARM``), takes off and lands
(``MAV_CMD_NAV_TAKEOFF``, ``MAV_CMD_NAV_LAND``), checks every
``COMMAND_ACK`` (a refusal raises :class:`CommandRefusedError` naming the
``MAV_RESULT``; no answer raises :class:`LinkTimeoutError`), and merges
``LOCAL_POSITION_NED``, ``ATTITUDE`` and ``ODOMETRY`` into state estimates in
gapflyt's z-up frames (x north, y west, z up; body x forward, y left, z up).

The default address ``udpin:0.0.0.0:14540`` is where PX4 sends to an
offboard companion (its SITL ``mavlink`` instance for the onboard API);
against the loopback peer it is ``udpin:127.0.0.1:0`` (see :meth:`MavlinkVehicle.open_port`).
"""

from __future__ import annotations

import math
import queue
import threading
import time
from dataclasses import dataclass

import numpy as np

from gapflyt._shared.validation import check_choice, check_integer, check_real
from gapflyt.errors import InvalidInputError
from gapflyt.links.errors import CommandRefusedError, LinkTimeoutError
from gapflyt.links.failsafe import FailsafeConfig
from gapflyt.links.linked_vehicle import LinkedVehicle, StreamConfig, VehicleSpec
from gapflyt.links.mavlink_protocol import (
    ARDUPILOT_COPTER_GUIDED,
    AUTOPILOTS,
    FORCE_DISARM_MAGIC,
    PX4_CUSTOM_MAIN_MODE_OFFBOARD,
    SETPOINT_FRAMES,
    VELOCITY_TYPE_MASK,
    load_mavutil,
    setpoint_fields,
)
from gapflyt.links.messages import Z_DOWN_TO_Z_UP, StateEstimate, VelocityCommand, aircraft_rotation
from gapflyt.links.video import FramedH264Receiver
from gapflyt.vehicle.airframe import BEBOP2_TX2_BODY, BEBOP2_TX2_MASS_KG

__all__ = ["DEFAULT_MAVLINK_SPEC", "MavlinkConfig", "MavlinkOdometry", "MavlinkVehicle"]

#: Airframe assumed when none is given: the paper's Bebop 2 with a TX2 (give your vehicle's own).
DEFAULT_MAVLINK_SPEC = VehicleSpec(mass_kg=BEBOP2_TX2_MASS_KG, body=BEBOP2_TX2_BODY, velocity_time_constant_s=0.3)
#: Connection strings the link accepts (pymavlink's prefixes for UDP and TCP).
URL_PREFIXES = ("udpin:", "udpout:", "tcp:", "tcpin:")
#: Messages that carry the state estimate.
STATE_MESSAGES = ("LOCAL_POSITION_NED", "ATTITUDE", "ODOMETRY")
#: A failsafe land or an emergency is sent this many times without waiting for its ACK.
UNANSWERED_REPEATS = 3
#: Fraction of the take-off height at which the take-off counts as done.
TAKEOFF_REACHED_FRACTION = 0.9
# MAV_FRAME ids of ODOMETRY's child frame whose velocity is in body axes.
_BODY_FRAME_IDS = (8, 12)  # MAV_FRAME_BODY_NED, MAV_FRAME_BODY_FRD


@dataclass(frozen=True)
class MavlinkConfig:
    """How to reach the autopilot and drive it.

    Parameters
    ----------
    url : str
        pymavlink connection string, ``udpin:HOST:PORT`` (listen), ``udpout:HOST:PORT``, ``tcp:HOST:PORT``.
    autopilot : {"px4", "ardupilot"}
    setpoint_frame : {"body_offset_ned", "local_ned"}
        Frame of the velocity set-points.
    heartbeat_rate_hz : float
        Rate of the client's heartbeat, Hz, in [0.5, 10].
    source_system, source_component : int
        The client's MAVLink ids (default 255 and 191, ``MAV_COMP_ID_ONBOARD_COMPUTER``).
    offboard_preroll_s : float
        Set-points stream this long before PX4 is asked for OFFBOARD, seconds (>= 0).
    takeoff_timeout_s : float
        Longest wait for the vehicle to reach the take-off height, seconds (> 0).
    retries : int
        Extra tries of a command that got no ACK (>= 0).
    video_host : str
        Local address of the camera's H.264 stream.
    video_port : int or None
        Local UDP port of the camera's H.264 stream (Annex B in datagrams, as
        a companion's pipeline sends it, e.g. GStreamer
        ``x264enc tune=zerolatency ! h264parse ! udpsink port=5600``; 0: an
        ephemeral port); None: no camera through the link.
    """

    url: str = "udpin:0.0.0.0:14540"
    autopilot: str = "px4"
    setpoint_frame: str = "body_offset_ned"
    heartbeat_rate_hz: float = 1.0
    source_system: int = 255
    source_component: int = 191
    offboard_preroll_s: float = 0.5
    takeoff_timeout_s: float = 15.0
    retries: int = 1
    video_host: str = "0.0.0.0"
    video_port: int | None = None

    def __post_init__(self):
        port = check_integer(self.video_port, "video_port", 0, allow_none=True)
        if port is not None and port > 65535:
            raise InvalidInputError(f"video_port must be a UDP port in [0, 65535], got {port}")
        if not isinstance(self.url, str) or not self.url.startswith(URL_PREFIXES) or self.url.count(":") != 2:
            raise InvalidInputError(f"url must look like 'udpin:HOST:PORT' (prefixes {', '.join(URL_PREFIXES)}), "
                                    f"got {self.url!r}")
        check_choice(self.autopilot, "autopilot", AUTOPILOTS)
        check_choice(self.setpoint_frame, "setpoint_frame", SETPOINT_FRAMES)
        object.__setattr__(self, "heartbeat_rate_hz", check_real(self.heartbeat_rate_hz, "heartbeat_rate_hz", 0.5, 10.0))
        for name in ("source_system", "source_component"):
            value = check_integer(getattr(self, name), name, 1)
            if value > 255:
                raise InvalidInputError(f"{name} must be an integer in [1, 255], got {value}")
        object.__setattr__(self, "offboard_preroll_s", check_real(self.offboard_preroll_s, "offboard_preroll_s", 0.0))
        object.__setattr__(self, "takeoff_timeout_s",
                           check_real(self.takeoff_timeout_s, "takeoff_timeout_s", 0.0, low_open=True))
        check_integer(self.retries, "retries", 0)


class MavlinkOdometry:
    """Merge ``LOCAL_POSITION_NED``, ``ATTITUDE`` and ``ODOMETRY`` into z-up :class:`StateEstimate`\\ s.

    Position and velocity come from the latest of ``LOCAL_POSITION_NED`` and
    ``ODOMETRY``, the attitude and rates from the latest of ``ATTITUDE`` and
    ``ODOMETRY``; an estimate is made on every such message once both are known.
    """

    def __init__(self):
        self._position = self._velocity = self._rotation = None
        self._rates = np.zeros(3)
        self._vehicle_time_s = math.nan

    def update(self, msg, received_s: float) -> StateEstimate | None:
        kind = msg.get_type()
        if kind == "LOCAL_POSITION_NED":
            self._position = Z_DOWN_TO_Z_UP @ np.array([msg.x, msg.y, msg.z])
            self._velocity = Z_DOWN_TO_Z_UP @ np.array([msg.vx, msg.vy, msg.vz])
            self._vehicle_time_s = msg.time_boot_ms / 1000.0
        elif kind == "ATTITUDE":
            self._rotation = aircraft_rotation(msg.roll, msg.pitch, msg.yaw)
            self._rates = Z_DOWN_TO_Z_UP @ np.array([msg.rollspeed, msg.pitchspeed, msg.yawspeed])
            self._vehicle_time_s = msg.time_boot_ms / 1000.0
        elif kind == "ODOMETRY":
            self._odometry(msg)
        else:
            return None
        if self._position is None or self._rotation is None:
            return None
        return StateEstimate(received_s=received_s, position=self._position, velocity=self._velocity,
                             rotation=self._rotation, body_rates=self._rates, vehicle_time_s=self._vehicle_time_s)

    def _odometry(self, msg) -> None:
        from scipy.spatial.transform import Rotation

        w, x, y, z = msg.q
        r_ned = Rotation.from_quat([x, y, z, w]).as_matrix()
        velocity = np.array([msg.vx, msg.vy, msg.vz])
        if msg.child_frame_id in _BODY_FRAME_IDS:
            velocity = r_ned @ velocity
        self._position = Z_DOWN_TO_Z_UP @ np.array([msg.x, msg.y, msg.z])
        self._velocity = Z_DOWN_TO_Z_UP @ velocity
        self._rotation = Z_DOWN_TO_Z_UP @ r_ned @ Z_DOWN_TO_Z_UP
        self._rates = Z_DOWN_TO_Z_UP @ np.array([msg.rollspeed, msg.pitchspeed, msg.yawspeed])
        self._vehicle_time_s = msg.time_usec / 1e6


class MavlinkVehicle(LinkedVehicle):
    """A PX4 or ArduPilot vehicle flown over MAVLink (see the module notes).

    Parameters
    ----------
    config : MavlinkConfig
    stream : StreamConfig
    failsafe : FailsafeConfig
    spec : VehicleSpec
        Default :data:`DEFAULT_MAVLINK_SPEC`.
    dry_run : bool
        Print the messages, send nothing.
    echo : callable, optional
        Receives the dry-run lines.
    """

    link_name = "mavlink"

    def __init__(self, config: MavlinkConfig | None = None, stream: StreamConfig | None = None,
                 failsafe: FailsafeConfig | None = None, spec: VehicleSpec = DEFAULT_MAVLINK_SPEC, *,
                 dry_run: bool = False, echo=None):
        super().__init__(spec, stream, failsafe, dry_run=dry_run, echo=echo)
        self.config = config if config is not None else MavlinkConfig()
        self._mavutil = None if dry_run else load_mavutil()
        self._conn = None
        self._send_lock = threading.Lock()
        self._command_lock = threading.Lock()
        self._acks: queue.Queue = queue.Queue()
        self._heartbeat = threading.Event()
        self._first_state = threading.Event()
        self._odometry = MavlinkOdometry()
        self._target = (1, 1)
        self.vehicle_heartbeat = None
        self._started_s = time.monotonic()
        self._streaming_since_s = math.inf
        self._last_heartbeat_sent_s = -math.inf
        self._stop_receiving = threading.Event()
        self._receiver: threading.Thread | None = None
        self._video: FramedH264Receiver | None = None
        #: The bound port of the camera stream (after :meth:`open_port`), or None.
        self.video_port: int | None = None

    # ----------------------------------------------------------------- link
    def open_port(self) -> tuple[str, int] | None:
        """Open the connection (``connect`` does it too); returns the bound address of a ``udpin`` URL."""
        if self._conn is None:
            self._conn = self._mavutil.mavlink_connection(self.config.url, source_system=self.config.source_system,
                                                          source_component=self.config.source_component)
        if self.config.video_port is not None and self._video is None:
            self._video = FramedH264Receiver(self.config.video_host, self.config.video_port,
                                             self._deliver_stamped_frame).start()
            self.video_port = self._video.port
        port = getattr(self._conn, "port", None)
        return port.getsockname() if self.config.url.startswith("udpin:") and port is not None else None

    def _deliver_stamped_frame(self, image: np.ndarray, capture_s: float) -> None:
        """A frame stamped at its capture on the autopilot's boot clock, the clock of its state messages."""
        self.reception.add_frame(image, self.reception.local_time(capture_s), stamp_s=capture_s)

    def _open(self, timeout_s: float) -> None:
        self.open_port()
        self._receiver = threading.Thread(target=self._receive, name="mavlink-receiver", daemon=True)
        self._receiver.start()
        if not self._heartbeat.wait(timeout_s):
            raise LinkTimeoutError(f"no heartbeat from the autopilot at {self.config.url} within {timeout_s:g} s")
        self._send_heartbeat(time.monotonic())
        if not self._first_state.wait(timeout_s):
            raise LinkTimeoutError(f"no LOCAL_POSITION_NED/ATTITUDE/ODOMETRY within {timeout_s:g} s")
        self._streaming_since_s = time.monotonic()

    def _close(self) -> None:
        self._stop_receiving.set()
        if self._receiver is not None:
            self._receiver.join(timeout=1.0)
        if self._conn is not None:
            self._conn.close()
        if self._video is not None:
            self._video.close()

    def _receive(self) -> None:
        while not self._stop_receiving.is_set():
            try:
                msg = self._conn.recv_match(blocking=True, timeout=0.1)
            except OSError:
                return
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            now = time.monotonic()
            kind = msg.get_type()
            if kind == "HEARTBEAT" and not self._heartbeat.is_set():
                self._target = (msg.get_srcSystem(), msg.get_srcComponent())
            if msg.get_srcSystem() != self._target[0]:
                continue
            self._note_received(now)
            if kind == "HEARTBEAT":
                self.vehicle_heartbeat = msg
                self._heartbeat.set()
            elif kind == "COMMAND_ACK":
                self._acks.put(msg)
            elif kind in STATE_MESSAGES:
                estimate = self._odometry.update(msg, now)
                if estimate is not None:
                    self._deliver_estimate(estimate)
                    self._first_state.set()

    def _send(self, name: str, *fields) -> None:
        with self._send_lock:
            getattr(self._conn.mav, f"{name}_send")(*fields)

    def _send_heartbeat(self, now: float) -> None:
        m = self._mavutil.mavlink
        self._send("heartbeat", m.MAV_TYPE_ONBOARD_CONTROLLER, m.MAV_AUTOPILOT_INVALID, 0, 0, m.MAV_STATE_ACTIVE)
        self._last_heartbeat_sent_s = now

    def _periodic(self, now: float) -> None:
        if now - self._last_heartbeat_sent_s >= 1.0 / self.config.heartbeat_rate_hz:
            self._send_heartbeat(now)

    # ------------------------------------------------------------- set-points
    def _setpoint(self, command: VelocityCommand) -> tuple[int, float, float, float, float]:
        estimate = self.state()
        return setpoint_fields(command, self.config.setpoint_frame, 0.0 if estimate is None else estimate.yaw_rad)

    def _encode_setpoint(self, command: VelocityCommand) -> str:
        frame, vx, vy, vz, yaw_rate = self._setpoint(command)
        return (f"SET_POSITION_TARGET_LOCAL_NED frame={frame} type_mask={VELOCITY_TYPE_MASK} "
                f"v=({vx:.3f}, {vy:.3f}, {vz:.3f}) yaw_rate={yaw_rate:.3f}")

    def _send_setpoint(self, command: VelocityCommand) -> None:
        frame, vx, vy, vz, yaw_rate = self._setpoint(command)
        t, c = self._target
        self._send("set_position_target_local_ned", self._time_boot_ms(), t, c, frame, VELOCITY_TYPE_MASK,
                   0.0, 0.0, 0.0, vx, vy, vz, 0.0, 0.0, 0.0, 0.0, yaw_rate)

    def _time_boot_ms(self) -> int:
        return int((time.monotonic() - self._started_s) * 1000.0) & 0xFFFFFFFF

    # ---------------------------------------------------------------- actions
    def launch(self, height_m: float = 1.0) -> None:
        """PX4: arm, take off, OFFBOARD. ArduPilot: GUIDED, arm, take off (it takes off in GUIDED only)."""
        if self.config.autopilot == "ardupilot":
            self.enter_velocity_mode()
            self.arm()
            self.takeoff(height_m)
        else:
            super().launch(height_m)

    def _send_action(self, name: str, failsafe: str = "", height_m: float | None = None) -> None:
        m = self._mavutil.mavlink
        if name == "arm":
            self._acked_command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        elif name == "takeoff":
            # PX4 reads param7 as an altitude above mean sea level (NaN: its MIS_TAKEOFF_ALT);
            # ArduPilot as metres above home.
            altitude = height_m if self.config.autopilot == "ardupilot" else math.nan
            self._acked_command(m.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 0.0, math.nan, math.nan, math.nan, altitude)
            self._wait_for_height(height_m)
        elif name == "enter_velocity_mode":
            if self.config.autopilot == "px4":
                time.sleep(max(0.0, self._streaming_since_s + self.config.offboard_preroll_s - time.monotonic()))
                mode = PX4_CUSTOM_MAIN_MODE_OFFBOARD
            else:
                mode = ARDUPILOT_COPTER_GUIDED
            self._acked_command(m.MAV_CMD_DO_SET_MODE, float(m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(mode), 0.0)
        elif name == "land" and not failsafe:
            self._acked_command(m.MAV_CMD_NAV_LAND)
        else:  # a failsafe land or an emergency: never wait on a link that may be gone
            command, params = ((m.MAV_CMD_NAV_LAND, ()) if name == "land"
                               else (m.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, float(FORCE_DISARM_MAGIC))))
            for attempt in range(UNANSWERED_REPEATS):
                self._send_command_long(command, attempt, params)

    def _send_command_long(self, command: int, confirmation: int, params) -> None:
        p = (list(params) + [0.0] * 7)[:7]
        self._send("command_long", self._target[0], self._target[1], command, confirmation, *p)

    def _acked_command(self, command: int, *params: float) -> None:
        """Send a ``COMMAND_LONG`` and wait for its ``COMMAND_ACK``; raise on a refusal or no answer."""
        m = self._mavutil.mavlink
        name = m.enums["MAV_CMD"][command].name if command in m.enums["MAV_CMD"] else str(command)
        timeout = self.stream.command_timeout_s
        with self._command_lock:
            while not self._acks.empty():
                self._acks.get_nowait()
            for attempt in range(1 + self.config.retries):
                self._send_command_long(command, attempt, params)
                deadline = time.monotonic() + timeout
                while (remaining := deadline - time.monotonic()) > 0:
                    try:
                        ack = self._acks.get(timeout=remaining)
                    except queue.Empty:
                        break
                    if ack.command != command or ack.result == m.MAV_RESULT_IN_PROGRESS:
                        continue
                    if ack.result == m.MAV_RESULT_ACCEPTED:
                        return
                    result = m.enums["MAV_RESULT"][ack.result].name if ack.result in m.enums["MAV_RESULT"] \
                        else str(ack.result)
                    raise CommandRefusedError(f"the {self.config.autopilot} autopilot refused {name}: {result}")
        raise LinkTimeoutError(f"no COMMAND_ACK for {name} within {timeout:g} s ({1 + self.config.retries} tries)")

    def _wait_for_height(self, height_m: float) -> None:
        deadline = time.monotonic() + self.config.takeoff_timeout_s
        while time.monotonic() < deadline:
            estimate = self.state()
            if estimate is not None and estimate.position[2] >= TAKEOFF_REACHED_FRACTION * height_m:
                return
            time.sleep(0.02)
        raise LinkTimeoutError(f"the vehicle did not reach {TAKEOFF_REACHED_FRACTION:.0%} of the take-off height "
                               f"{height_m:g} m within {self.config.takeoff_timeout_s:g} s")
