"""A vehicle behind a link: the template the Tello and MAVLink adapters fill in.

:class:`LinkedVehicle` extends the flight code's
:class:`~gapflyt.vehicle.interface.VehicleInterface` with what a real vehicle
adds: the link itself. It owns one thread that streams the latest velocity
command at ``command_rate_hz`` (autopilots drop out of their velocity mode
when set-points stop), runs the failsafe watchdogs on every tick and sends
the link's periodic messages (a MAVLink heartbeat). The adapters implement
the protocol: opening the link, encoding and sending a set-point, the
actions (arm, take off, land, emergency) and delivering state estimates and
camera frames as they arrive.

Usage (the mission integration)::

    vehicle = TelloVehicle(TelloConfig(address="192.168.10.1"))
    with vehicle, land_on_interrupt(vehicle):
        vehicle.connect()
        vehicle.launch(height_m=1.0)
        while flying:
            estimate = vehicle.state()            # StateEstimate or None
            frame = vehicle.latest_frame()        # CameraFrame or None
            if vehicle.active_failsafe is not None:
                break                             # map its reason onto ExitStatus
            vehicle.send_world_velocity(v, yaw_rate)
        vehicle.land()

``dry_run=True`` prints every command and action instead of sending it, and
feeds the vehicle a first-order response of its own commands as the state.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from gapflyt._shared.validation import check_real
from gapflyt.errors import InvalidInputError
from gapflyt.links.failsafe import (
    FailsafeConfig,
    FailsafeEvent,
    FailsafeLatch,
    FailsafeReason,
    geofence_breach,
    limit_command,
    watchdog_reason,
)
from gapflyt.links.kinematics import FirstOrderVelocity
from gapflyt.links.messages import HOVER, LinkState, StateEstimate, VelocityCommand, yaw_rotation
from gapflyt.links.reception import Reception
from gapflyt.vehicle.body import ClearanceEllipsoid
from gapflyt.vehicle.camera_mount import CameraFrame
from gapflyt.vehicle.interface import VehicleInterface

__all__ = ["LinkedVehicle", "StreamConfig", "VehicleSpec", "first_order_speed_up_distance_m"]

#: Smallest command rate the links accept: autopilots want set-points at 20 Hz or more, Hz.
MIN_COMMAND_RATE_HZ = 20.0
#: Fraction of a speed change after which the autopilot counts as having reached the speed.
REACHED_FRACTION = 0.98


def first_order_speed_up_distance_m(time_constant_s: float, speed_mps: float, from_speed_mps: float = 0.0) -> float:
    """Distance a first-order velocity response covers until it is 98 % of the way from one speed to another.

    With ``v(t) = v1 + (v0 - v1) exp(-t / tau)`` and ``t98 = -tau ln(0.02)``,
    the distance is ``v1 t98 + (v0 - v1) tau 0.98``, metres (signed).
    """
    t_reached = -time_constant_s * math.log(1.0 - REACHED_FRACTION)
    return speed_mps * t_reached + (from_speed_mps - speed_mps) * time_constant_s * REACHED_FRACTION


@dataclass(frozen=True)
class VehicleSpec:
    """What the flight code knows of a real vehicle's airframe and autopilot.

    Parameters
    ----------
    mass_kg : float
        Flying mass, kg (> 0).
    body : ClearanceEllipsoid
        Clearance ellipsoid, body frame.
    velocity_time_constant_s : float
        Time constant of the autopilot's response to a velocity set-point,
        seconds (> 0); it gives :meth:`LinkedVehicle.speed_up_distance_m`.
    """

    mass_kg: float
    body: ClearanceEllipsoid
    velocity_time_constant_s: float = 0.3

    def __post_init__(self):
        object.__setattr__(self, "mass_kg", check_real(self.mass_kg, "mass_kg", 0.0, low_open=True))
        if not isinstance(self.body, ClearanceEllipsoid):
            raise InvalidInputError(f"body must be a ClearanceEllipsoid, got {type(self.body).__name__}")
        object.__setattr__(self, "velocity_time_constant_s",
                           check_real(self.velocity_time_constant_s, "velocity_time_constant_s", 0.0, low_open=True))


@dataclass(frozen=True)
class StreamConfig:
    """Rates and timeouts of a link.

    Parameters
    ----------
    command_rate_hz : float
        The latest command is re-sent at this rate at least, Hz (>= 20).
    connect_timeout_s : float
        Handshake and first state estimate, seconds (> 0).
    command_timeout_s : float
        Answer to one action (take-off, mode switch, arming), seconds (> 0).
    """

    command_rate_hz: float = 30.0
    connect_timeout_s: float = 3.0
    command_timeout_s: float = 2.0

    def __post_init__(self):
        object.__setattr__(self, "command_rate_hz",
                           check_real(self.command_rate_hz, "command_rate_hz", MIN_COMMAND_RATE_HZ, 1000.0))
        for name in ("connect_timeout_s", "command_timeout_s"):
            object.__setattr__(self, name, check_real(getattr(self, name), name, 0.0, low_open=True))


def _print_dry_run(text: str) -> None:
    print(f"[dry-run] {text}", flush=True)


class LinkedVehicle(VehicleInterface):
    """A vehicle flown over a link; subclasses implement the protocol hooks (``_open`` ... ``_send_action``).

    Parameters
    ----------
    spec : VehicleSpec
    stream : StreamConfig
    failsafe : FailsafeConfig
    dry_run : bool
        Print the commands and actions and send nothing.
    echo : callable, optional
        Receives each dry-run line (default: print to stdout).
    """

    #: Name used in logs and dry-run lines.
    link_name = "link"

    def __init__(self, spec: VehicleSpec, stream: StreamConfig | None = None,
                 failsafe: FailsafeConfig | None = None, *, dry_run: bool = False, echo=None):
        if not isinstance(spec, VehicleSpec):
            raise InvalidInputError(f"spec must be a VehicleSpec, got {type(spec).__name__}")
        self.spec = spec
        self.stream = stream if stream is not None else StreamConfig()
        self.failsafe_config = failsafe if failsafe is not None else FailsafeConfig()
        self.dry_run = bool(dry_run)
        self._echo = echo if echo is not None else _print_dry_run
        self._lock = threading.RLock()
        self._latch = FailsafeLatch(self.failsafe_config)
        self._estimate: StateEstimate | None = None
        #: The estimates of the last seconds and the latest frame (:meth:`Reception.wait_frame` waits for the next).
        self.reception = Reception()
        self._last_state_s = self._last_received_s = -math.inf
        self._latest_command = HOVER
        self._last_sent_s = -math.inf
        self._sent: deque[tuple[float, VelocityCommand]] = deque(maxlen=100_000)
        self._watching = self._streaming = self._closed = False
        self._landing_sent = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._dry_model = FirstOrderVelocity(spec.velocity_time_constant_s) if self.dry_run else None

    # ------------------------------------------------------------ VehicleInterface
    @property
    def control_abstraction(self) -> str:
        """``cmd_vel``: world velocities go through :meth:`send_world_velocity`."""
        return "cmd_vel"

    @property
    def mass_kg(self) -> float:
        return self.spec.mass_kg

    @property
    def body(self) -> ClearanceEllipsoid:
        return self.spec.body

    def speed_up_distance_m(self, speed_mps: float, from_speed_mps: float = 0.0) -> float:
        return first_order_speed_up_distance_m(self.spec.velocity_time_constant_s, speed_mps, from_speed_mps)

    # ------------------------------------------------------------------ lifecycle
    def connect(self) -> None:
        """Open the link, do the handshake, wait for the first state; then start streaming and watching."""
        if self.dry_run:
            self._echo(f"{self.link_name}: connect")
            self._deliver_estimate(self._dry_model.estimate(time.monotonic()))
        else:
            self._open(self.stream.connect_timeout_s)
        now = time.monotonic()
        with self._lock:
            self._last_state_s = max(self._last_state_s, now)
            self._last_received_s = max(self._last_received_s, now)
            self._watching = self._streaming = True
        self._thread = threading.Thread(target=self._run, name=f"{self.link_name}-stream", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop streaming and close the link (idempotent). It does not land: call :meth:`land` first."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if not self.dry_run:
            self._close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -------------------------------------------------------------------- actions
    def arm(self) -> None:
        """Arm the motors (a Tello arms at take-off: no-op there)."""
        self._action("arm")

    def takeoff(self, height_m: float = 1.0) -> None:
        """Take off and climb to `height_m` above the take-off point, metres."""
        self._action("takeoff", height_m=check_real(height_m, "height_m", 0.2, 10.0))

    def enter_velocity_mode(self) -> None:
        """Switch the autopilot into the mode that follows velocity set-points (PX4 offboard, ArduPilot guided)."""
        self._action("enter_velocity_mode")

    def launch(self, height_m: float = 1.0) -> None:
        """Arm, take off to `height_m` and enter the velocity mode, in the order the autopilot needs."""
        self.arm()
        self.takeoff(height_m)
        self.enter_velocity_mode()

    def land(self) -> None:
        """Stop streaming set-points and land (nothing more once a land has gone out, by a failsafe for one)."""
        with self._lock:
            self._streaming = False
        if self._landing_sent.is_set():
            return
        self._action("land")
        self._landing_sent.set()

    def emergency(self) -> None:
        """Stop the motors now (the vehicle falls)."""
        with self._lock:
            self._streaming = False
        self._action("emergency")
        self._landing_sent.set()

    def interrupt(self) -> None:
        """Ctrl-C: hover for ``interrupt_hover_s``, then land (see :func:`~gapflyt.links.failsafe.land_on_interrupt`)."""
        with self._lock:
            self._latch.trigger(FailsafeReason.INTERRUPTED, time.monotonic(), "interrupted by the user")

    def wait_landed(self, timeout_s: float) -> bool:
        """Wait until a land (or emergency) command has gone out; False on timeout."""
        return self._landing_sent.wait(timeout_s)

    # ------------------------------------------------------------------- commands
    def send_velocity(self, vx_mps: float, vy_mps: float, vz_mps: float, yaw_rate_radps: float = 0.0) -> VelocityCommand:
        """Command a body-frame velocity (x forward, y left, z up; m/s) and yaw rate (rad/s, CCW).

        The command is limited (speed, geofence) and sent at once; the stream
        repeats it until the next one. While a failsafe is latched the
        command is ignored and the hover continues.

        Returns
        -------
        VelocityCommand
            What was sent (HOVER while a failsafe overrides).
        """
        command = VelocityCommand(vx_mps, vy_mps, vz_mps, yaw_rate_radps)
        now = time.monotonic()
        with self._lock:
            limited, reasons = limit_command(self.failsafe_config, command, self._estimate)
            self._latch.note_limits(reasons, now, f"commanded {command}")
            self._latest_command = limited
            if self._latch.overriding or not self._streaming:
                return HOVER
        self._transmit(limited, now)
        return limited

    def send_world_velocity(self, velocity_mps, yaw_rate_radps: float = 0.0) -> VelocityCommand:
        """Command a velocity in the odometry frame, (3,) m/s, turned into the body frame by the latest heading."""
        v = np.asarray(velocity_mps, dtype=float).reshape(3)
        estimate = self._estimate
        yaw = 0.0 if estimate is None else estimate.yaw_rad
        body = yaw_rotation(yaw).T @ v
        return self.send_velocity(float(body[0]), float(body[1]), float(body[2]), yaw_rate_radps)

    def hover(self) -> VelocityCommand:
        """Command zero velocity."""
        return self.send_velocity(0.0, 0.0, 0.0, 0.0)

    # ---------------------------------------------------------------- observation
    def state(self) -> StateEstimate | None:
        """The latest state estimate, or None before the first."""
        return self._estimate

    def latest_frame(self) -> CameraFrame | None:
        """The latest decoded camera frame (timed by its capture where the link says, else by its arrival), or None."""
        return self.reception.frame

    @property
    def link_state(self) -> LinkState:
        """The link as the watchdogs see it now."""
        if self._closed:
            return LinkState.CLOSED
        if not self._watching:
            return LinkState.CONNECTING
        now = time.monotonic()
        reason = watchdog_reason(self.failsafe_config, now, self._last_state_s, self._last_received_s)
        return {FailsafeReason.LINK_LOST: LinkState.LOST,
                FailsafeReason.STALE_STATE: LinkState.STALE_STATE}.get(reason, LinkState.OK)

    @property
    def active_failsafe(self) -> FailsafeEvent | None:
        """The latched failsafe that overrides the mission, or None."""
        return self._latch.active

    @property
    def failsafe_events(self) -> tuple[FailsafeEvent, ...]:
        """Every failsafe event so far, command limits included, in order."""
        with self._lock:
            return tuple(self._latch.events)

    def sent_commands(self) -> list[tuple[float, VelocityCommand]]:
        """(send time on the monotonic clock, command) of every set-point sent, in order."""
        with self._lock:
            return list(self._sent)

    # ------------------------------------------------- for the adapters' threads
    def _deliver_estimate(self, estimate: StateEstimate) -> None:
        with self._lock:
            self._estimate = estimate
            self.reception.add_estimate(estimate)
            self._last_state_s = self._last_received_s = max(self._last_received_s, estimate.received_s)

    def _note_received(self, time_s: float) -> None:
        with self._lock:
            self._last_received_s = max(self._last_received_s, time_s)

    # ------------------------------------------------------------- the stream
    def _run(self) -> None:
        period = 1.0 / self.stream.command_rate_hz
        next_tick = time.monotonic()
        while not self._stop.is_set():
            self._tick(time.monotonic(), period)
            next_tick += period
            self._stop.wait(max(0.0, next_tick - time.monotonic()))

    def _tick(self, now: float, period: float) -> None:
        land = False
        with self._lock:
            reason = watchdog_reason(self.failsafe_config, now, self._last_state_s, self._last_received_s)
            if reason is not None:
                self._latch.trigger(reason, now, f"last state {now - self._last_state_s:.3f} s ago, "
                                                 f"last datagram {now - self._last_received_s:.3f} s ago")
            outside = geofence_breach(self.failsafe_config, self._estimate)
            if outside is not None:
                self._latch.trigger(FailsafeReason.GEOFENCE_BREACH, now, outside)
            if self._latch.land_due(now) and not self._landing_sent.is_set():
                self._streaming, land = False, True
            command = HOVER if self._latch.overriding else self._latest_command
            due = self._streaming and now - self._last_sent_s >= 0.9 * period
        if land:
            self._failsafe_land()
        elif due:
            self._transmit(command, now)
        if self.dry_run:
            self._deliver_estimate(self._dry_step(command if self._streaming else HOVER, period, now))
        else:
            self._periodic(now)

    def _dry_step(self, command: VelocityCommand, dt: float, now: float) -> StateEstimate:
        self._dry_model.step(command, dt)
        return self._dry_model.estimate(now)

    def _transmit(self, command: VelocityCommand, now: float) -> None:
        if self.dry_run:
            self._echo(f"{self.link_name}: {self._encode_setpoint(command)}")
        else:
            self._send_setpoint(command)
        with self._lock:
            self._last_sent_s = now
            self._sent.append((now, command))

    def _failsafe_land(self) -> None:
        event = self._latch.active
        self._action("land", failsafe=event.reason.value if event else "")
        self._landing_sent.set()

    def _action(self, name: str, **arguments) -> None:
        if self.dry_run:
            args = " ".join(f"{k}={v}" for k, v in arguments.items())
            self._echo(f"{self.link_name}: {name} {args}".rstrip())
            return
        self._send_action(name, **arguments)

    # ------------------------------------------------------ protocol hooks
    def _open(self, timeout_s: float) -> None:
        """Open the sockets, do the handshake and wait for the first state estimate."""
        raise NotImplementedError

    def _close(self) -> None:
        raise NotImplementedError

    def _encode_setpoint(self, command: VelocityCommand) -> str:
        """The set-point as it goes on the wire, human-readable (dry-run output, logs)."""
        raise NotImplementedError

    def _send_setpoint(self, command: VelocityCommand) -> None:
        raise NotImplementedError

    def _send_action(self, name: str, **arguments) -> None:
        """Run one action (arm, takeoff, enter_velocity_mode, land, emergency); ``failsafe=`` marks a failsafe land that must not block."""
        raise NotImplementedError

    def _periodic(self, now: float) -> None:
        """Called on every stream tick (a heartbeat, for example)."""
