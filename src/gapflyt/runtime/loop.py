"""The real-time loop: the onboard mission over a :class:`~gapflyt.links.LinkedVehicle`, at wall-clock speed.

Each tick of the camera's rate (``mount.frame_rate_hz``) it

1. looks at the link's failsafes: a latched one ends the mission with its
   own :class:`~gapflyt.mission.status.ExitStatus` (:data:`FAILSAFE_STATUS`)
   and the link's override (hover, or land) stays in charge;
2. reads the latest state estimate; when there is none, or it is older than
   the stale-state limit, the mission is not run and the vehicle is told to
   hover (it never flies on stale state; the link's watchdog latches the
   failsafe a tick later);
3. runs the unchanged :class:`~gapflyt.mission.GapFlytMission` on the
   estimate (in the mission frame, :class:`~gapflyt.runtime.frames.MissionFrame`)
   and hands it the newest camera frame, paired with the estimate of its
   exposure (``video_delay_s`` before its arrival);
4. sends the mission's world velocity, turned into the odometry frame, as
   the link's command.

The mission ends with its own status (an abort), with TRAVERSED once the
camera is ``traversed_margin_m`` beyond the tracked wall plane by odometry,
with TIMEOUT, or with a verdict from `stop_when` (a HIL referee); then the
vehicle hovers ``after_hover_s`` and lands. Ctrl-C (in the main thread)
hovers, lands and ends INTERRUPTED_LANDED.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from gapflyt.errors import InvalidInputError
from gapflyt.links.errors import LinkError
from gapflyt.links.failsafe import FailsafeAction, FailsafeEvent, FailsafeReason, land_on_interrupt
from gapflyt.links.linked_vehicle import LinkedVehicle
from gapflyt.mission.state_machine import GapFlytMission
from gapflyt.mission.status import ExitStatus, MissionPhase
from gapflyt.runtime.config import RuntimeConfig
from gapflyt.runtime.frames import EstimateHistory, MissionFrame
from gapflyt.runtime.latency import LatencyCompensatedServo
from gapflyt.runtime.perception import FrameFeeder
from gapflyt.runtime.timing import LoopTiming

__all__ = ["FAILSAFE_STATUS", "MissionRuntime", "RuntimeResult", "failsafe_status"]

LOGGER = logging.getLogger("gapflyt.runtime")

#: The exit status of each failsafe that ends a flight.
FAILSAFE_STATUS = {
    FailsafeReason.STALE_STATE: ExitStatus.STATE_STALE_HOVER,
    FailsafeReason.LINK_LOST: ExitStatus.LINK_LOST_LANDED,
    FailsafeReason.GEOFENCE_BREACH: ExitStatus.GEOFENCE_LANDED,
    FailsafeReason.INTERRUPTED: ExitStatus.INTERRUPTED_LANDED,
}
#: Longest wait for a failsafe's landing command to go out, seconds.
LANDING_WAIT_S = 5.0
#: During a scan, the vehicle hovers once the mission has been busy with a frame this many control periods
#: (the scan's analysis; an ordinary scan frame takes microseconds).
BUSY_HOVER_PERIODS = 1.5
#: How often `stop_when` is asked, seconds.
STOP_CHECK_PERIOD_S = 0.2


def failsafe_status(event: FailsafeEvent) -> ExitStatus:
    """The exit status of a failsafe that ends the flight."""
    try:
        return FAILSAFE_STATUS[event.reason]
    except KeyError:
        raise InvalidInputError(f"failsafe {event.reason.value!r} limits commands and ends no flight") from None


@dataclass(eq=False)
class RuntimeResult:
    """Outcome and record of one mission flown over a link.

    Attributes
    ----------
    status : ExitStatus
    detail : str
        Why, in words (a failsafe's detail, for one).
    mission_time_s : float
        From the mission's start to its end, seconds (wall clock).
    failsafe_events : tuple of FailsafeEvent
        Every failsafe event of the flight, command limits included.
    phase_times_s : list of (float, MissionPhase)
    scans, redetections : int
    frames_received, frames_used : int
        Camera frames that arrived during the mission, and those handed to it.
    stale_ticks : int
        Ticks on which the estimate was missing or stale (hover sent, mission not run).
    times_s, positions : ndarray (N,), ndarray (N, 3)
        Mission-frame trajectory by odometry, one row per tick.
    """

    status: ExitStatus
    detail: str
    mission_time_s: float
    failsafe_events: tuple
    phase_times_s: list
    scans: int
    redetections: int
    frames_received: int
    frames_used: int
    stale_ticks: int
    times_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    timing: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """JSON-ready figures (no trajectory)."""
        return {
            "status": self.status.name, "reason": self.status.value, "detail": self.detail,
            "mission_time_s": self.mission_time_s, "scans": self.scans, "redetections": self.redetections,
            "frames_received": self.frames_received, "frames_used": self.frames_used,
            "stale_ticks": self.stale_ticks, "phases": [[t, p.value] for t, p in self.phase_times_s],
            "timing": self.timing,
            "failsafe_events": [{"reason": e.reason.value, "action": e.action.value, "time_s": e.time_s,
                                 "detail": e.detail} for e in self.failsafe_events],
        }


class _Run:
    """The mutable record of one flight."""

    def __init__(self, frame: MissionFrame | None):
        self.frame = frame
        self.history = EstimateHistory()
        self.stale_ticks = self.busy_ticks = 0
        self.times: list[float] = []
        self.positions: list[np.ndarray] = []
        self.timing = LoopTiming()
        self.feeder: FrameFeeder | None = None


class MissionRuntime:
    """Fly `mission` on `vehicle` in real time (see the module notes).

    Parameters
    ----------
    vehicle : LinkedVehicle
        Not yet connected; :meth:`run` connects, launches and lands it (it does not close it).
    mission : GapFlytMission
        Built on `vehicle` (its interface) and the camera's mount.
    config : RuntimeConfig, optional
    stop_when : callable, optional
        ``stop_when() -> ExitStatus | None``, asked every 0.2 s: a status ends
        the mission with it (a HIL referee that knows the truth).
    """

    def __init__(self, vehicle: LinkedVehicle, mission: GapFlytMission, config: RuntimeConfig | None = None, *,
                 stop_when: Callable[[], ExitStatus | None] | None = None):
        if not isinstance(vehicle, LinkedVehicle):
            raise InvalidInputError(f"vehicle must be a LinkedVehicle, got {type(vehicle).__name__}")
        if not isinstance(mission, GapFlytMission):
            raise InvalidInputError(f"mission must be a GapFlytMission, got {type(mission).__name__}")
        if mission.vehicle.control_abstraction != "cmd_vel":
            raise InvalidInputError("a linked vehicle takes velocity commands: the mission must use cmd_vel")
        self.vehicle, self.mission = vehicle, mission
        self.config = config if config is not None else RuntimeConfig()
        self.stop_when = stop_when
        self.time_limit_s = self.config.time_limit_s or mission.config.time_limit_s
        self.period_s = 1.0 / mission.mount.frame_rate_hz

    def run(self) -> RuntimeResult:
        """Connect, launch, fly the mission, hover and land; returns how it ended.

        Raises
        ------
        LinkError
            When the link cannot be opened or the vehicle refuses to launch
            (nothing has flown then, or the link's failsafes are in charge).
        """
        vehicle = self.vehicle
        interrupt = land_on_interrupt(vehicle, LANDING_WAIT_S) \
            if threading.current_thread() is threading.main_thread() else contextlib.nullcontext()
        vehicle.connect()
        run = None
        try:
            with interrupt:
                vehicle.launch(self.config.takeoff_height_m)
                run = _Run(MissionFrame(self._fresh_estimate()))
                if self.config.predict_servo:
                    self._compensate_servo(run)
                status, detail = self._fly(run)
        except KeyboardInterrupt:
            status, detail = ExitStatus.INTERRUPTED_LANDED, "interrupted by the user"
            if run is None:
                run = _Run(None if vehicle.state() is None else MissionFrame(vehicle.state()))
        self._finish(status)
        return self._result(run, status, detail)

    def _compensate_servo(self, run: _Run) -> None:
        """Wrap the mission's servo so that it acts on the error predicted to when its command acts."""
        if isinstance(self.mission.controller, LatencyCompensatedServo):
            return

        def delay_s(capture_s: float) -> float:
            return run.frame.time(time.monotonic()) - capture_s + self.config.command_latency_s

        def velocity():
            estimate = self.vehicle.state()
            return None if estimate is None else run.frame.state(estimate).velocity

        self.mission.controller = LatencyCompensatedServo(self.mission.controller, delay_s, velocity)

    # ------------------------------------------------------------------ ticks
    def _fresh_estimate(self):
        deadline = time.monotonic() + self.vehicle.stream.connect_timeout_s
        while time.monotonic() < deadline:
            estimate = self.vehicle.state()
            if estimate is not None and estimate.age_s(time.monotonic()) <= self.vehicle.failsafe_config.stale_state_s:
                return estimate
            time.sleep(0.01)
        raise LinkError(f"no fresh state estimate within {self.vehicle.stream.connect_timeout_s:g} s of the take-off")

    def _fly(self, run: _Run) -> tuple[ExitStatus, str]:
        run.feeder = FrameFeeder(self.vehicle, self.mission, run.frame, run.history, self.config.video_delay_s,
                                 run.timing, after_frame=lambda: self._send_command(run, time.monotonic())).start()
        try:
            return self._control_loop(run)
        finally:
            run.feeder.stop()

    def _control_loop(self, run: _Run) -> tuple[ExitStatus, str]:
        next_tick = next_check = time.monotonic()
        while True:
            now = time.monotonic()
            event = self.vehicle.active_failsafe
            if event is not None:
                return failsafe_status(event), event.detail
            if run.feeder.error is not None:
                raise run.feeder.error
            if self.stop_when is not None and now >= next_check:
                next_check = now + STOP_CHECK_PERIOD_S
                verdict = self.stop_when()
                if verdict is not None:
                    return verdict, "stopped by the referee"
            run.timing.tick(now)
            ended = self._tick(run, now)
            if ended is not None:
                return ended
            next_tick += self.period_s
            time.sleep(max(0.0, next_tick - time.monotonic()))
            next_tick = max(next_tick, time.monotonic() - self.period_s)  # a slow tick does not start a burst

    def _fresh(self, now: float):
        """The latest estimate if it is fresh, else None."""
        estimate = self.vehicle.state()
        if estimate is None or estimate.age_s(now) > self.vehicle.failsafe_config.stale_state_s:
            return None
        return estimate

    def _tick(self, run: _Run, now: float) -> tuple[ExitStatus, str] | None:
        """One control tick; returns (status, detail) when the mission has ended."""
        vehicle, mission = self.vehicle, self.mission
        estimate = self._fresh(now)
        if estimate is None:
            run.stale_ticks += 1
            vehicle.hover()  # never fly on stale state
            return None
        run.feeder.pull_estimates()  # every estimate, for the frames' pairing
        state = run.frame.state(estimate)
        run.times.append(state.time_s)
        run.positions.append(state.position)
        if not run.feeder.lock.acquire(blocking=False):
            # The mission is busy with a frame: keep the set-points flowing; hover while a scan is analysed.
            run.busy_ticks += 1
            if mission.phase is MissionPhase.SCAN and now - run.feeder.busy_since_s > BUSY_HOVER_PERIODS * self.period_s:
                vehicle.hover()
            return None
        try:
            mission.update(state)
            if mission.status is not None:
                return mission.status, "the mission ended itself"
            if self._traversed(state):
                return ExitStatus.TRAVERSED, f"{self.config.traversed_margin_m:g} m beyond the tracked wall plane"
            if state.time_s > self.time_limit_s:
                return ExitStatus.TIMEOUT, f"no end within {self.time_limit_s:g} s"
            self._send_command(run, now)
        finally:
            run.feeder.lock.release()
        return None

    def _send_command(self, run: _Run, now: float) -> None:
        """Send the mission's command (with the mission lock held), unless the state is stale."""
        if self._fresh(now) is None:
            self.vehicle.hover()
            return
        self.vehicle.send_world_velocity(run.frame.to_odometry(self.mission.command["cmd_v"]))

    def _traversed(self, state) -> bool:
        mission = self.mission
        if mission.phase is not MissionPhase.TRAVERSE or mission.track is None:
            return False
        return mission.track.camera_distance(state) < -self.config.traversed_margin_m

    # ----------------------------------------------------------------- ending
    def _finish(self, status: ExitStatus) -> None:
        vehicle = self.vehicle
        if vehicle.active_failsafe is not None and vehicle.active_failsafe.action is not FailsafeAction.HOVER:
            vehicle.wait_landed(LANDING_WAIT_S)  # the link lands by itself (lost link, geofence, Ctrl-C)
            return
        LOGGER.info("mission ended: %s; hovering %.1f s", status.value, self.config.after_hover_s)
        deadline = time.monotonic() + self.config.after_hover_s
        while time.monotonic() < deadline:
            vehicle.hover()
            time.sleep(self.period_s)
        if self.config.land:
            try:
                vehicle.land()
            except LinkError as exc:  # the vehicle lands on its own when the link is gone
                LOGGER.warning("land was not acknowledged: %s", exc)

    def _result(self, run: _Run, status: ExitStatus, detail: str) -> RuntimeResult:
        mission = self.mission
        return RuntimeResult(
            status=status, detail=detail,
            mission_time_s=0.0 if run.frame is None else run.frame.time(time.monotonic()),
            failsafe_events=self.vehicle.failsafe_events, phase_times_s=list(mission.phase_times),
            scans=mission.scans, redetections=mission.redetections,
            frames_received=0 if run.feeder is None else run.feeder.frames_received,
            frames_used=0 if run.feeder is None else run.feeder.frames_used, stale_ticks=run.stale_ticks,
            times_s=np.asarray(run.times), positions=np.asarray(run.positions).reshape(-1, 3),
            timing={**run.timing.summary(), "busy_ticks": run.busy_ticks},
        )
