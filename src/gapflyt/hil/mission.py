"""One GapFlyt mission flown hardware-in-the-loop: the real-vehicle stack against a loopback peer.

:func:`fly_hil_mission` starts a peer process on 127.0.0.1 that flies a
:class:`~gapflyt.hil.world.SimulatedWorld` (rotorpy, the onboard camera, the
judge) behind the Tello or MAVLink protocol, with the link impaired by
``netem`` (latency, jitter, loss on every datagram, video included); connects
the unchanged client (:class:`~gapflyt.links.TelloVehicle` or
:class:`~gapflyt.links.MavlinkVehicle`) to it; and flies the unchanged mission
with the real-time loop (:class:`~gapflyt.runtime.MissionRuntime`). The
peer, which knows the truth, referees: the runtime asks it every 0.2 s for
the judge's verdict (and stops at a final one), and it reports the flight's
truth at the end over its control pipe.

Video: Tello, the H.264 stream on the video port the client asked for with
``port``; MAVLink, a separate UDP channel to the client's ``video_port``
(MAVLink carries no video). Both are 576×384 at 30 Hz, the mount's, so the
mission's inputs are the simulator's.

The simulated airframe is the Bebop 2 + TX2 whichever protocol speaks for it,
so the client's :class:`~gapflyt.links.VehicleSpec` is that airframe's
(:data:`HIL_SPEC`).
"""

from __future__ import annotations

import functools
import statistics
from dataclasses import dataclass, field

from gapflyt._shared.validation import check_bool, check_choice, check_integer, check_real
from gapflyt.control.visual_servo import make_visual_servo
from gapflyt.hil.mavlink_peer import MavlinkPeerConfig
from gapflyt.hil.peer_base import PeerConfig
from gapflyt.hil.peer_process import PEER_KINDS, PeerProcess
from gapflyt.hil.tello_peer import TelloPeerConfig
from gapflyt.hil.world import SimulatedWorld, WorldConfig
from gapflyt.links import (
    FailsafeConfig,
    MavlinkConfig,
    MavlinkVehicle,
    NetemConfig,
    StreamConfig,
    TelloConfig,
    TelloVehicle,
    VehicleSpec,
)
from gapflyt.links.mavlink_protocol import setpoint_fields
from gapflyt.links.tello_protocol import velocity_to_sticks
from gapflyt.mission.config import MissionConfig
from gapflyt.mission.state_machine import GapFlytMission
from gapflyt.mission.status import ExitStatus
from gapflyt.runtime import MissionRuntime, RuntimeConfig, RuntimeResult
from gapflyt.sim.judge import Crossing
from gapflyt.vehicle.airframe import BEBOP2_TX2_BODY, BEBOP2_TX2_MASS_KG
from gapflyt.vehicle.camera_mount import CameraMount

__all__ = ["HIL_SPEC", "LOOPBACK_VIDEO_DELAY_S", "HilConfig", "HilResult", "command_latencies_ms", "fly_hil_mission"]

#: The simulated airframe as the client knows it. The time constant is the
#: first-order fit to the rotorpy model's step response (``gapflyt bench hil --step-response``).
HIL_SPEC = VehicleSpec(mass_kg=BEBOP2_TX2_MASS_KG, body=BEBOP2_TX2_BODY, velocity_time_constant_s=0.3)
#: Time from a frame's exposure to its arrival beyond the state's own delay on the loopback link (render, encode,
#: decode), seconds: measured on the MAVLink peer's stamped frames, which go through the same renderer and encoder
#: (arrival less the stamp's local time, median -0.8 and -0.1 ms over seeds 100 and 101 at 40 ms and 2 %, p90
#: 2-4 ms; 2026-12-15). One frame period, assumed before, paired the Tello's frames with estimates 33 ms late:
#: dense Tello scans then measured the wall 12 % short (0.86-0.88 of the truth; 0.91-0.98 paired at 0).
LOOPBACK_VIDEO_DELAY_S = 0.0
#: The judge's final verdicts and the exit status each gives.
VERDICT_STATUS = {
    Crossing.PASSED.name: ExitStatus.PASSED_THROUGH_GAP,
    Crossing.COLLIDED.name: ExitStatus.COLLIDED_WITH_WALL,
    Crossing.REACHED_BACKGROUND.name: ExitStatus.REACHED_BACKGROUND,
}


@dataclass(frozen=True)
class HilConfig:
    """One HIL trial.

    Parameters
    ----------
    vehicle : {"tello", "mavlink"}
    seed : int
        Seeds the scene, the camera noise and the link's impairment.
    speed_mps : float
        The mission's forward speed, m/s.
    latency_ms, jitter_ms, loss : float
        Impairment of every datagram, both ways (:class:`~gapflyt.links.NetemConfig`).
    video_loss : float or None
        Loss on the video channel alone (None: `loss`), to tell video and control losses apart.
    cut_state_after_s : float or None
        Stop the peer's state stream this long after the mission's start
        (the stale-state test); None: never.
    autopilot : {"px4", "ardupilot"}
        The MAVLink peer's autopilot.
    failsafe : FailsafeConfig
        The client's failsafes (speed limit, geofence ...).
    takeoff_height_m : float
        Height of the take-off, where the scene's flight starts, metres.
    predict_servo : bool
        The runtime's latency compensation of the servo (:class:`~gapflyt.runtime.RuntimeConfig`).
    video_delay_s : float or None
        The runtime's pairing delay of frames without a capture stamp (the
        Tello's); None: :data:`LOOPBACK_VIDEO_DELAY_S`, the loopback peer's
        own. The link's latency is left out: the state estimates arrive as
        late as the frames, so it cancels.
    """

    vehicle: str = "tello"
    seed: int = 0
    speed_mps: float = 2.5
    latency_ms: float = 0.0
    jitter_ms: float = 0.0
    loss: float = 0.0
    video_loss: float | None = None
    cut_state_after_s: float | None = None
    autopilot: str = "px4"
    failsafe: FailsafeConfig = field(default_factory=FailsafeConfig)
    takeoff_height_m: float = 1.0
    video_delay_s: float | None = None
    predict_servo: bool = True

    def __post_init__(self):
        check_choice(self.vehicle, "vehicle", PEER_KINDS)
        check_integer(self.seed, "seed", 0)
        check_real(self.speed_mps, "speed_mps", 0.0, 10.0, low_open=True)
        NetemConfig(self.latency_ms, self.jitter_ms, self.loss, self.seed)  # validates the impairment
        check_real(self.video_loss, "video_loss", 0.0, 1.0, high_open=True, allow_none=True)
        check_real(self.cut_state_after_s, "cut_state_after_s", 0.0, allow_none=True)
        check_choice(self.autopilot, "autopilot", ("px4", "ardupilot"))
        check_real(self.takeoff_height_m, "takeoff_height_m", 0.2, 10.0)
        check_real(self.video_delay_s, "video_delay_s", 0.0, 5.0, allow_none=True)
        check_bool(self.predict_servo, "predict_servo")

    @property
    def netem(self) -> NetemConfig:
        return NetemConfig(self.latency_ms, self.jitter_ms, self.loss, self.seed)

    @property
    def video_netem(self) -> NetemConfig | None:
        """The video channel's impairment when its loss differs (None: :attr:`netem`)."""
        if self.video_loss is None:
            return None
        return NetemConfig(self.latency_ms, self.jitter_ms, self.video_loss, self.seed + 1)


@dataclass(eq=False)
class HilResult:
    """Outcome of one HIL trial: the judge's verdict over the runtime's own end.

    Attributes
    ----------
    status : ExitStatus
        The judge's final verdict if it has one, else the runtime's status.
    runtime : RuntimeResult
    report : dict
        The peer's report (verdict, clearance, crossing speed, truth).
    cmd_latencies_ms : list of float
        Command-to-peer latencies less the emulated delay, milliseconds.
    state_cut_s : float or None
        When the state stream was cut (monotonic clock).
    stopped_after_cut_s : float or None
        From the cut to the first hover (or land) command at the peer, seconds.
    """

    status: ExitStatus
    runtime: RuntimeResult
    report: dict
    cmd_latencies_ms: list
    state_cut_s: float | None = None
    stopped_after_cut_s: float | None = None

    @property
    def success(self) -> bool:
        return self.status is ExitStatus.PASSED_THROUGH_GAP

    def summary(self) -> dict:
        latency = statistics.median(self.cmd_latencies_ms) if self.cmd_latencies_ms else None
        return {"status": self.status.name, "reason": self.status.value, "success": self.success,
                "runtime": self.runtime.summary(), "peer": self.report, "median_cmd_latency_ms": latency,
                "stopped_after_cut_s": self.stopped_after_cut_s}


def _peer_settings(config: HilConfig, mount: CameraMount) -> PeerConfig:
    return PeerConfig(physics_rate_hz=100.0, state_rate_hz=30.0, video_rate_hz=mount.frame_rate_hz,
                      netem=config.netem, video_netem=config.video_netem, takeoff_height_m=config.takeoff_height_m, climb_speed_mps=1.0,
                      setpoint_timeout_s=0.5 if config.vehicle == "mavlink" else None)


def _start(config: HilConfig, mount: CameraMount):
    """The peer process (started) and the client vehicle (not connected)."""
    world = functools.partial(SimulatedWorld, WorldConfig(seed=config.seed, takeoff_height_m=config.takeoff_height_m,
                                                          mount=mount))
    stream = StreamConfig(connect_timeout_s=10.0, command_timeout_s=3.0)
    settings = _peer_settings(config, mount)
    if config.vehicle == "tello":
        peer = PeerProcess("tello", TelloPeerConfig(peer=settings), world_factory=world).start()
        client = TelloConfig(address="127.0.0.1", command_port=peer.ports["command"], local_host="127.0.0.1",
                             state_port=0, video_port=0, takeoff_timeout_s=10.0)
        return peer, TelloVehicle(client, stream, config.failsafe, spec=HIL_SPEC)
    vehicle = MavlinkVehicle(MavlinkConfig(url="udpin:127.0.0.1:0", autopilot=config.autopilot,
                                           video_host="127.0.0.1", video_port=0), stream, config.failsafe,
                             spec=HIL_SPEC)
    port = vehicle.open_port()[1]
    peer_config = MavlinkPeerConfig(client_port=port, autopilot=config.autopilot, peer=settings,
                                    video_port=vehicle.video_port)
    try:
        return PeerProcess("mavlink", peer_config, world_factory=world).start(), vehicle
    except BaseException:
        vehicle.close()
        raise


class _Referee:
    """Asks the peer for the judge's verdict; cuts the state stream when the trial says so."""

    def __init__(self, peer: PeerProcess, cut_after_s: float | None):
        self.peer, self.cut_after_s = peer, cut_after_s
        self.started_s: float | None = None
        self.cut_s: float | None = None

    def __call__(self) -> ExitStatus | None:
        import time

        now = time.monotonic()
        self.started_s = now if self.started_s is None else self.started_s
        if self.cut_after_s is not None and self.cut_s is None and now - self.started_s >= self.cut_after_s:
            self.cut_s = self.peer.request("pause_state")
        report = self.peer.request("report")
        return VERDICT_STATUS[report["verdict"]] if report["final"] else None


def fly_hil_mission(config: HilConfig, mission_config: MissionConfig | None = None,
                    mount: CameraMount | None = None) -> HilResult:
    """Fly one mission over the loopback link of `config.vehicle` (see the module notes); cleans up its peer.

    Returns
    -------
    HilResult
    """
    mount = mount or CameraMount()
    mission_config = mission_config or MissionConfig(forward_speed_mps=config.speed_mps)
    peer, vehicle = _start(config, mount)
    try:
        controller = make_visual_servo("cmd_vel", vehicle.mass_kg, mission_config.max_tilt_deg)
        mission = GapFlytMission(mission_config, vehicle, mount, controller)
        delay = LOOPBACK_VIDEO_DELAY_S if config.video_delay_s is None else config.video_delay_s
        referee = _Referee(peer, config.cut_state_after_s)
        # The emulated link's latency is the known command latency (on a vehicle: measure it).
        runtime = MissionRuntime(vehicle, mission, RuntimeConfig(takeoff_height_m=config.takeoff_height_m,
                                                                 video_delay_s=delay,
                                                                 command_latency_s=config.latency_ms / 1000.0,
                                                                 predict_servo=config.predict_servo),
                                 stop_when=referee)
        result = runtime.run()
        report = peer.request("report")
        records = peer.records(kinds=("rc", "setpoint"))
        sent = vehicle.sent_commands()
    finally:
        vehicle.close()
        peer.stop()
    status = VERDICT_STATUS.get(report["verdict"], result.status)
    if result.status in (ExitStatus.STATE_STALE_HOVER, ExitStatus.LINK_LOST_LANDED) and not report["final"]:
        status = result.status
    latencies = command_latencies_ms(config, vehicle, sent, records)
    stopped = None if referee.cut_s is None else _first_hover_after(records, referee.cut_s, config.vehicle)
    return HilResult(status, result, report, latencies, referee.cut_s, stopped)


def _wire_key(kind: str, values: tuple) -> tuple:
    """What identifies a command on the wire: the rc sticks, or the set-point's velocity to the millimetre/s."""
    return tuple(values) if kind == "rc" else tuple(round(float(v), 3) for v in values[1:4])


def command_latencies_ms(config: HilConfig, vehicle, sent: list, records: list) -> list[float]:
    """Latency of each changed command from the client's send to the peer's receipt, less the emulated delay, ms.

    A command is matched with the first arrival of its wire encoding after
    it was sent (repeats of an unchanged command are skipped: the stream
    re-sends the latest one, so they cannot be told apart).
    """
    if config.vehicle == "tello":
        c = vehicle.config
        keys = [tuple(velocity_to_sticks(cmd, c.stick_gain_pct_per_mps, c.yaw_gain_pct_per_radps, c.stick_limit_pct))
                for _, cmd in sent]
        kind = "rc"
    else:
        keys = [tuple(round(v, 3) for v in setpoint_fields(cmd, vehicle.config.setpoint_frame, 0.0)[1:4])
                for _, cmd in sent]
        kind = "setpoint"
    arrivals = [(t, _wire_key(k, v)) for t, k, v in records if k == kind]
    latencies, j, previous = [], 0, None
    for (t_sent, _), key in zip(sent, keys):
        if key == previous:
            continue
        previous = key
        while j < len(arrivals) and arrivals[j][0] < t_sent:
            j += 1
        match = next((t for t, k in arrivals[j:j + 10] if k == key), None)
        if match is not None:
            latencies.append((match - t_sent) * 1000.0 - config.latency_ms)
    return latencies


def _first_hover_after(records: list, cut_s: float, vehicle: str) -> float | None:
    """Seconds from the cut to the command from which the peer received only zero velocities (hover)."""
    kind = "rc" if vehicle == "tello" else "setpoint"
    stopped = None
    for t, k, values in records:
        if t < cut_s or k != kind:
            continue
        zero = not any(values) if k == "rc" else not any(values[1:5])
        stopped = (stopped if stopped is not None else t) if zero else None
    return None if stopped is None else stopped - cut_s
