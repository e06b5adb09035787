"""Client-side failsafes: watchdogs on the state and the link, a geofence, a speed limit, Ctrl-C.

What flight stacks promise, applied on the companion side of the link so that
it holds for any vehicle:

* no state estimate for ``stale_state_s`` (0.3 s) → stop and hover;
* nothing from the vehicle for ``link_lost_s`` (1 s) → land;
* outside the geofence box → land; inside it, the part of a command that
  would leave the box within ``lookahead_s`` is removed;
* every command is limited to ``max_speed_mps`` and ``max_yaw_rate_radps``;
* Ctrl-C (:func:`land_on_interrupt`) → hover ``interrupt_hover_s``, then land.

Each trigger is an :class:`FailsafeEvent` with its own :class:`FailsafeReason`
(the mission maps the reasons that end a flight onto its exit status), and
is logged on the ``gapflyt.links.failsafe`` logger. A triggered failsafe is
latched: the mission's later commands are overridden until the flight ends.
"""

from __future__ import annotations

import contextlib
import enum
import logging
import math
import signal
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from gapflyt._shared.validation import check_real
from gapflyt.errors import InvalidInputError
from gapflyt.links.messages import StateEstimate, VelocityCommand, yaw_rotation

__all__ = [
    "FailsafeAction", "FailsafeConfig", "FailsafeEvent", "FailsafeLatch", "FailsafeReason", "Geofence",
    "geofence_breach", "limit_command", "land_on_interrupt", "watchdog_reason",
]

LOGGER = logging.getLogger("gapflyt.links.failsafe")


class FailsafeAction(enum.Enum):
    """What the link does about a failsafe."""

    #: The command was changed (limited) and sent.
    LIMIT = "limit"
    #: Zero velocity is streamed instead of the mission's commands.
    HOVER = "hover"
    #: Hover for ``interrupt_hover_s``, then land.
    HOVER_THEN_LAND = "hover_then_land"
    #: Land now.
    LAND = "land"


class FailsafeReason(enum.Enum):
    """Why a failsafe acted. The reasons with ``ends_flight`` map onto the mission's exit status."""

    STALE_STATE = "stale_state"
    LINK_LOST = "link_lost"
    GEOFENCE_BREACH = "geofence_breach"
    INTERRUPTED = "interrupted"
    #: A command faster than the speed (or yaw-rate) limit was scaled down.
    SPEED_LIMITED = "speed_limited"
    #: A command that would leave the geofence was cut at its boundary.
    GEOFENCE_LIMITED = "geofence_limited"

    @property
    def action(self) -> FailsafeAction:
        """The action this reason takes."""
        return _ACTIONS[self]

    @property
    def ends_flight(self) -> bool:
        """True for the reasons that override the mission (hover or land), False for command limits."""
        return self.action is not FailsafeAction.LIMIT


_ACTIONS = {
    FailsafeReason.STALE_STATE: FailsafeAction.HOVER,
    FailsafeReason.LINK_LOST: FailsafeAction.LAND,
    FailsafeReason.GEOFENCE_BREACH: FailsafeAction.LAND,
    FailsafeReason.INTERRUPTED: FailsafeAction.HOVER_THEN_LAND,
    FailsafeReason.SPEED_LIMITED: FailsafeAction.LIMIT,
    FailsafeReason.GEOFENCE_LIMITED: FailsafeAction.LIMIT,
}
# Escalation order of the overriding actions: a later trigger only acts when it is more severe.
_SEVERITY = {FailsafeAction.HOVER: 1, FailsafeAction.HOVER_THEN_LAND: 2, FailsafeAction.LAND: 3}


def _check_triple(value, name: str) -> tuple[float, float, float]:
    try:
        items = tuple(value)
    except TypeError:
        items = ()
    if len(items) != 3:
        raise InvalidInputError(f"{name} must be three numbers (x, y, z) in metres, got {value!r}")
    return tuple(check_real(v, f"{name}[{i}]") for i, v in enumerate(items))


@dataclass(frozen=True)
class Geofence:
    """An axis-aligned box in the odometry frame that the vehicle must stay in.

    Parameters
    ----------
    low_m, high_m : (float, float, float)
        Opposite corners (x, y, z), metres; ``low_m < high_m`` on every axis.
    lookahead_s : float
        A command component that would carry the vehicle out of the box
        within this time is removed, seconds (>= 0).
    """

    low_m: tuple[float, float, float]
    high_m: tuple[float, float, float]
    lookahead_s: float = 0.5

    def __post_init__(self):
        low, high = _check_triple(self.low_m, "low_m"), _check_triple(self.high_m, "high_m")
        if not all(lo < hi for lo, hi in zip(low, high)):
            raise InvalidInputError(f"geofence low_m must be below high_m on every axis, got {low} and {high}")
        object.__setattr__(self, "low_m", low)
        object.__setattr__(self, "high_m", high)
        object.__setattr__(self, "lookahead_s", check_real(self.lookahead_s, "lookahead_s", 0.0))

    def contains(self, position) -> bool:
        """True when `position` (3,), metres, lies inside the box or on its boundary."""
        p = np.asarray(position, dtype=float)
        return bool(np.all(p >= self.low_m) and np.all(p <= self.high_m))


@dataclass(frozen=True)
class FailsafeConfig:
    """Limits of the client-side failsafes.

    Parameters
    ----------
    stale_state_s : float
        No state estimate for this long → hover, seconds (> 0).
    link_lost_s : float
        Nothing received for this long → land, seconds (> `stale_state_s`).
    max_speed_mps : float
        Largest commanded speed (norm of the linear velocity), m/s (> 0).
    max_yaw_rate_radps : float
        Largest commanded yaw rate, rad/s (> 0).
    geofence : Geofence or None
        Box to stay in; None: no geofence.
    interrupt_hover_s : float
        Hover time after Ctrl-C before landing, seconds (>= 0).
    """

    stale_state_s: float = 0.3
    link_lost_s: float = 1.0
    max_speed_mps: float = 3.0
    max_yaw_rate_radps: float = 1.0
    geofence: Geofence | None = None
    interrupt_hover_s: float = 1.0

    def __post_init__(self):
        stale = check_real(self.stale_state_s, "stale_state_s", 0.0, low_open=True)
        object.__setattr__(self, "stale_state_s", stale)
        object.__setattr__(self, "link_lost_s", check_real(self.link_lost_s, "link_lost_s", stale, low_open=True))
        object.__setattr__(self, "max_speed_mps", check_real(self.max_speed_mps, "max_speed_mps", 0.0, low_open=True))
        object.__setattr__(self, "max_yaw_rate_radps",
                           check_real(self.max_yaw_rate_radps, "max_yaw_rate_radps", 0.0, low_open=True))
        object.__setattr__(self, "interrupt_hover_s", check_real(self.interrupt_hover_s, "interrupt_hover_s", 0.0))
        if self.geofence is not None and not isinstance(self.geofence, Geofence):
            raise InvalidInputError(f"geofence must be a Geofence or None, got {type(self.geofence).__name__}")


@dataclass(frozen=True)
class FailsafeEvent:
    """One failsafe trigger: why, when (client monotonic clock, s), what was done, and details."""

    reason: FailsafeReason
    time_s: float
    detail: str = ""

    @property
    def action(self) -> FailsafeAction:
        return self.reason.action


def watchdog_reason(config: FailsafeConfig, now_s: float, last_state_s: float,
                    last_received_s: float) -> FailsafeReason | None:
    """The watchdog that has run out, if any: LINK_LOST before STALE_STATE.

    Parameters
    ----------
    config : FailsafeConfig
    now_s, last_state_s, last_received_s : float
        Now, the arrival of the last state estimate and of the last datagram
        of any kind, client monotonic clock, seconds (the start of watching
        where nothing has arrived yet).
    """
    if now_s - last_received_s > config.link_lost_s:
        return FailsafeReason.LINK_LOST
    if now_s - last_state_s > config.stale_state_s:
        return FailsafeReason.STALE_STATE
    return None


def geofence_breach(config: FailsafeConfig, estimate: StateEstimate | None) -> str | None:
    """Why the vehicle is outside the geofence (for the event's detail), or None when it is inside or has no fence."""
    fence = config.geofence
    if fence is None or estimate is None or fence.contains(estimate.position):
        return None
    position = ", ".join(f"{v:.2f}" for v in estimate.position)
    return f"position ({position}) m outside the geofence {fence.low_m} .. {fence.high_m}"


def limit_command(config: FailsafeConfig, command: VelocityCommand,
                  estimate: StateEstimate | None) -> tuple[VelocityCommand, list[FailsafeReason]]:
    """Apply the speed limit and the geofence to `command`.

    Returns
    -------
    command : VelocityCommand
        The command to send.
    reasons : list of FailsafeReason
        SPEED_LIMITED and/or GEOFENCE_LIMITED where the command was changed.
    """
    reasons = []
    linear, yaw_rate = command.linear, command.yaw_rate_radps
    speed = float(np.linalg.norm(linear))
    if speed > config.max_speed_mps or abs(yaw_rate) > config.max_yaw_rate_radps:
        reasons.append(FailsafeReason.SPEED_LIMITED)
        if speed > config.max_speed_mps:
            linear = linear * (config.max_speed_mps / speed)
        yaw_rate = math.copysign(min(abs(yaw_rate), config.max_yaw_rate_radps), yaw_rate)
    fence = config.geofence
    if fence is not None and estimate is not None:
        to_odometry = yaw_rotation(estimate.yaw_rad)
        velocity = to_odometry @ linear
        ahead = estimate.position + velocity * fence.lookahead_s
        leaving = ((ahead > fence.high_m) & (velocity > 0)) | ((ahead < fence.low_m) & (velocity < 0))
        if np.any(leaving):
            reasons.append(FailsafeReason.GEOFENCE_LIMITED)
            linear = to_odometry.T @ np.where(leaving, 0.0, velocity)
    if not reasons:
        return command, reasons
    return VelocityCommand.from_linear(linear, yaw_rate), reasons


@dataclass
class FailsafeLatch:
    """The failsafe state of one flight: the events so far and the override they impose.

    Parameters
    ----------
    config : FailsafeConfig
    """

    config: FailsafeConfig
    events: list[FailsafeEvent] = field(default_factory=list)
    active: FailsafeEvent | None = None
    land_at_s: float | None = None
    _limiting: set = field(default_factory=set)

    def trigger(self, reason: FailsafeReason, now_s: float, detail: str = "") -> FailsafeEvent | None:
        """Latch an overriding failsafe; returns the new event, or None when one as severe is active."""
        action = reason.action
        if action is FailsafeAction.LIMIT:
            raise InvalidInputError(f"reason {reason.value!r} limits commands; use note_limits")
        if self.active is not None and _SEVERITY[action] <= _SEVERITY[self.active.action]:
            return None
        event = FailsafeEvent(reason, now_s, detail)
        self.events.append(event)
        self.active = event
        land_at = {FailsafeAction.LAND: now_s,
                   FailsafeAction.HOVER_THEN_LAND: now_s + self.config.interrupt_hover_s}.get(action)
        if land_at is not None:
            self.land_at_s = land_at if self.land_at_s is None else min(self.land_at_s, land_at)
        LOGGER.warning("failsafe %s at %.3f s: %s (%s)", reason.value, now_s, action.value, detail)
        return event

    def note_limits(self, reasons: list[FailsafeReason], now_s: float, detail: str = "") -> None:
        """Record the command limits that started acting now (each once per stretch of limiting)."""
        for reason in set(reasons) - self._limiting:
            self.events.append(FailsafeEvent(reason, now_s, detail))
            LOGGER.info("command limited (%s) at %.3f s: %s", reason.value, now_s, detail)
        self._limiting = set(reasons)

    @property
    def overriding(self) -> bool:
        """True when the mission's commands are replaced by hover (or landing)."""
        return self.active is not None

    def land_due(self, now_s: float) -> bool:
        """True once the latched failsafe asks for landing."""
        return self.land_at_s is not None and now_s >= self.land_at_s


class _Interruptible(Protocol):
    def interrupt(self) -> None: ...

    def wait_landed(self, timeout_s: float) -> bool: ...


@contextlib.contextmanager
def land_on_interrupt(vehicle: _Interruptible, wait_s: float = 5.0):
    """Within the block, Ctrl-C makes `vehicle` hover, then land; the KeyboardInterrupt then propagates.

    Parameters
    ----------
    vehicle : LinkedVehicle
        Anything with ``interrupt()`` and ``wait_landed(timeout_s)``.
    wait_s : float
        How long to wait for the landing command to go out before re-raising, seconds.

    Notes
    -----
    Python delivers signals to the main thread only, so use it there.
    """
    wait_s = check_real(wait_s, "wait_s", 0.0)
    previous = signal.getsignal(signal.SIGINT)

    def on_sigint(signum, frame):
        vehicle.interrupt()
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_sigint)
    try:
        yield vehicle
    except KeyboardInterrupt:
        vehicle.wait_landed(wait_s)
        raise
    finally:
        signal.signal(signal.SIGINT, previous)
