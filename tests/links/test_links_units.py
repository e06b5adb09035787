"""Link layer without processes: configuration checks, protocol conversions, failsafe logic, dry run, netem."""

from __future__ import annotations

import math
import os
import random
import signal
import socket
import sys
import threading
import time

import numpy as np
import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.hil.peer_base import PeerConfig
from gapflyt.hil.tello_peer import TelloPeerConfig, state_fields
from gapflyt.links import (
    FailsafeConfig,
    FailsafeReason,
    Geofence,
    MavlinkConfig,
    MavlinkVehicle,
    MissingExtraError,
    NetemConfig,
    NetemSocket,
    StreamConfig,
    TelloConfig,
    TelloVehicle,
    VelocityCommand,
    land_on_interrupt,
)
from gapflyt.links.failsafe import FailsafeLatch, limit_command, watchdog_reason
from gapflyt.links.linked_vehicle import first_order_speed_up_distance_m
from gapflyt.links.mavlink_protocol import command_from_setpoint, load_mavutil, setpoint_fields
from gapflyt.links.messages import StateEstimate, yaw_rotation
from gapflyt.links.tello import DjitellopyTransport
from gapflyt.links.tello_protocol import (
    format_state,
    parse_rc,
    parse_state,
    sticks_to_velocity,
    tello_rotation,
    velocity_to_sticks,
)
from gapflyt.links.tello_state import TelloStateFilter, hold_within, limited_first_order
from gapflyt.vehicle.state import VehicleState

SDK_STATE = "pitch:1;roll:-2;yaw:90;vgx:5;vgy:-3;vgz:0;templ:60;temph:62;tof:80;h:75;bat:87;baro:10.25;time:12;" \
            "agx:1.00;agy:-2.00;agz:-999.00;\r\n"


@pytest.mark.parametrize("build, field", [
    (lambda: VelocityCommand(math.nan, 0, 0), "vx_mps"),
    (lambda: FailsafeConfig(stale_state_s=0.5, link_lost_s=0.4), "link_lost_s"),
    (lambda: FailsafeConfig(max_speed_mps=0.0), "max_speed_mps"),
    (lambda: Geofence((0, 0, 0), (1, -1, 1)), "low_m"),
    (lambda: TelloConfig(stick_limit_pct=101), "stick_limit_pct"),
    (lambda: TelloConfig(address="tello"), "address"),
    (lambda: TelloConfig(state_port=70000), "state_port"),
    (lambda: TelloConfig(backend="serial"), "backend"),
    (lambda: MavlinkConfig(url="udp:1.2.3.4"), "url"),
    (lambda: MavlinkConfig(autopilot="betaflight"), "autopilot"),
    (lambda: StreamConfig(command_rate_hz=10.0), "command_rate_hz"),
    (lambda: NetemConfig(loss=1.0), "loss"),
    (lambda: NetemConfig(latency_ms=-1.0), "latency_ms"),
    (lambda: PeerConfig(video_rate_hz=-1.0), "video_rate_hz"),
    (lambda: TelloPeerConfig(full_stick_speed_mps=0.0), "full_stick_speed_mps"),
])
def test_bad_configuration_names_the_field(build, field):
    with pytest.raises(InvalidInputError, match=field):
        build()


def test_state_string_parses_and_round_trips():
    fields = parse_state(SDK_STATE)
    assert fields["yaw"] == 90 and fields["vgx"] == 5 and fields["baro"] == pytest.approx(10.25)
    assert parse_state(format_state(fields)) == pytest.approx(fields)
    assert "mpry" not in parse_state("mid:-2;mpry:0,0,0;yaw:3;")


def test_tello_state_filter_uses_z_up_frames():
    odometry = TelloStateFilter()
    first = odometry.update(parse_state(SDK_STATE), 10.0)
    # yaw 90° clockwise is -90° in the z-up frame; vgy -3 dm/s (to the left) is +0.3 m/s along y.
    assert first.yaw_rad == pytest.approx(-math.pi / 2, abs=0.05)
    assert first.velocity == pytest.approx([0.5, 0.3, 0.0])
    assert first.position[2] == pytest.approx(0.75) and first.battery_pct == 87
    # The same reading 0.1 s later with the same velocity commanded: x and y dead-reckoned by it.
    second = odometry.update(parse_state(SDK_STATE), 10.1, commanded_mps=(0.5, 0.3, 0.0))
    assert second.position[:2] == pytest.approx([0.05, 0.03], abs=0.002)


def test_hold_within_moves_only_as_far_as_the_reading_forces():
    assert hold_within(0.3, 0.0, 1.0) == pytest.approx(0.3)  # consistent with the reading: unchanged
    assert hold_within(0.3, 1.0, 1.0) == pytest.approx(0.5)  # the reading stepped: to its interval's edge
    assert hold_within(0.3, -2.0, 1.0) == pytest.approx(-1.5)


def _quantised_flight(filter_: TelloStateFilter, steps: int, gain_error: float = 1.0):
    """A first-order flight sampled at 30 Hz as Tello readings; yields (truth p, truth v, pitch, estimate)."""
    tau, dt = 0.3, 1 / 30
    v, p = np.zeros(3), np.array([0.0, 0.0, 1.0])
    for k in range(steps):
        command = np.array([0.212, 0.0, 0.212]) * (1 if k < steps // 2 else -1)
        v = v + (command - v) * (1 - math.exp(-dt / tau))
        p = p + v * dt
        pitch = 0.5 + 0.08 * math.sin(k / 4)  # a steady attitude that sits on a reading's edge
        text = format_state({"pitch": pitch, "roll": 0, "yaw": 10, "vgx": v[0] / 0.1, "vgy": -v[1] / 0.1,
                             "vgz": -v[2] / 0.1, "h": p[2] / 0.01})
        yield p, v, pitch, filter_.update(parse_state(text), k * dt, command * gain_error)


@pytest.mark.parametrize("gain_error", [1.0, 1.2])
def test_tello_state_filter_beats_the_raw_readings_of_a_slow_scan(gain_error):
    """Diagonal 0.3 m/s scan: velocity and height closer than the dm/s and cm readings, pitch without flips."""
    raw_v, raw_h, est_v, est_h, pitches = [], [], [], [], []
    for p, v, _, estimate in _quantised_flight(TelloStateFilter(0.3), 90, gain_error):
        raw_v.append(abs(round(v[0] / 0.1) * 0.1 - v[0]))
        raw_h.append(abs(round(p[2] / 0.01) * 0.01 - p[2]))
        est_v.append(abs(estimate.velocity[0] - v[0]))
        est_h.append(abs(estimate.position[2] - p[2]))
        pitches.append(math.degrees(math.asin(-estimate.rotation[2, 0])))
    assert max(est_v) <= 0.05 + 1e-9 and max(est_h) <= 0.005 + 1e-9  # never worse than the reading's interval
    assert np.mean(est_h) < 0.6 * np.mean(raw_h)
    if gain_error == 1.0:
        assert np.mean(est_v) < 0.5 * np.mean(raw_v)
    # The raw pitch flips between 0 and 1 degree; the estimate moves by what the readings force (< 0.2 degree).
    assert np.ptp(pitches[5:]) < 0.2


def test_tello_state_filter_dead_reckons_a_slowed_scan_without_the_readings_bias():
    """A scan slowed for a sparse stream, 0.06 m/s per axis: every speed reading says 1 dm/s (0.6 rounds up).

    A Gaussian update by that reading pulls x, which nothing else measures,
    onto 0.1 m/s (dead-reckoned travel 1.56 times the truth); as a bound only,
    the commanded first-order response keeps it.
    """
    tau, dt, speed = 0.3, 1 / 30, 0.06
    filter_ = TelloStateFilter(tau)
    v, p = np.zeros(3), np.array([0.0, 0.0, 1.0])
    command = np.array([speed, 0.0, speed])
    track = []
    for k in range(75):
        v = v + (command - v) * (1 - math.exp(-dt / tau))
        p = p + v * dt
        text = format_state({"pitch": 0, "roll": 0, "yaw": 0, "vgx": v[0] / 0.1, "vgy": 0, "vgz": -v[2] / 0.1,
                             "h": p[2] / 0.01})
        track.append((p.copy(), filter_.update(parse_state(text), k * dt, command).position))
    (p0, e0), (p1, e1) = track[30], track[-1]
    assert round(v[0] / 0.1) == 1  # the readings do say 1 dm/s
    assert (e1[0] - e0[0]) == pytest.approx(p1[0] - p0[0], rel=0.05)
    assert (e1[2] - e0[2]) == pytest.approx(p1[2] - p0[2], rel=0.05)


def test_limited_first_order_is_exponential_below_the_cap_and_ramps_above_it():
    # Below the cap (or without one): the exact first-order step.
    moved, v = limited_first_order(0.0, 0.2, 0.1, 0.13, 1.8)
    assert v == pytest.approx(0.2 * (1 - math.exp(-0.1 / 0.13)))
    assert moved == pytest.approx(0.2 * (0.1 - 0.13 * (1 - math.exp(-0.1 / 0.13))))
    assert limited_first_order(0.0, 2.5, 0.1, 0.13, None)[1] == pytest.approx(2.5 * (1 - math.exp(-0.1 / 0.13)))
    # 0 -> 2.5 m/s at 1.8 m/s^2: a ramp for (2.5 - 1.8 * 0.13) / 1.8 = 1.26 s, then the exponential tail.
    moved, v = limited_first_order(0.0, 2.5, 0.5, 0.13, 1.8)
    assert v == pytest.approx(0.9) and moved == pytest.approx(0.5 * 1.8 * 0.25)
    # Cut into steps, the same motion (the filter steps at whatever rate the state comes).
    total, v = 0.0, 0.0
    for _ in range(60):
        step, v = limited_first_order(v, 2.5, 0.05, 0.13, 1.8)
        total += step
    assert (total, v) == pytest.approx(limited_first_order(0.0, 2.5, 3.0, 0.13, 1.8))
    # Reversals ramp down as well.
    assert limited_first_order(2.5, -1.0, 0.5, 0.13, 1.8)[1] == pytest.approx(1.6)


def test_tello_state_filter_follows_an_acceleration_capped_approach():
    """0 -> 2.5 m/s at 1.8 m/s^2: the capped model dead-reckons x within 2 cm over 2 s, the uncapped one is far ahead."""
    dt, tau, cap = 1 / 30, 0.13, 1.8
    errors = {}
    for name, filter_ in (("capped", TelloStateFilter(tau, cap)), ("uncapped", TelloStateFilter(tau))):
        v = p = 0.0
        for k in range(60):
            moved, v = limited_first_order(v, 2.5, dt, tau, cap)
            p += moved
            text = format_state({"pitch": 0, "roll": 0, "yaw": 0, "vgx": v / 0.1, "vgy": 0, "vgz": 0, "h": 100})
            estimate = filter_.update(parse_state(text), k * dt, (2.5, 0.0, 0.0))
        errors[name] = abs(estimate.position[0] - p)
    assert errors["capped"] < 0.02 < errors["uncapped"]


def test_peer_state_fields_invert_the_client_conventions():
    rotation = tello_rotation(2.0, -3.0, 40.0)
    state = VehicleState(0.0, np.array([0.0, 0.0, 1.2]), np.array([0.4, -0.2, 0.1]), rotation, np.zeros(3))
    estimate = TelloStateFilter().update(parse_state(format_state(state_fields(state, 3.0))), 0.0)
    assert estimate.velocity == pytest.approx([0.4, -0.2, 0.1])
    assert estimate.rotation == pytest.approx(rotation, abs=0.02)
    assert estimate.position[2] == pytest.approx(1.2)


def test_sticks_map_body_velocities_with_gain_and_limit():
    command = VelocityCommand(0.3, -0.3, 0.15, 0.2)
    assert velocity_to_sticks(command, 100 / 3, 100 / math.radians(100), 100) == (10, 10, 5, -11)
    assert velocity_to_sticks(VelocityCommand(5.0, 0, 0), 100 / 3, 50, 60) == (0, 60, 0, 0)
    back = sticks_to_velocity((10, 10, 5, -11), 3.0, math.radians(100))
    assert back.linear == pytest.approx([0.3, -0.3, 0.15]) and back.yaw_rate_radps == pytest.approx(0.192, abs=0.01)
    assert parse_rc("rc 1 -2 3 -4") == (1, -2, 3, -4) and parse_rc("rc 1 2") is None


@pytest.mark.parametrize("frame", ["body_offset_ned", "local_ned"])
def test_mavlink_setpoint_round_trips(frame):
    command, yaw = VelocityCommand(0.5, 0.2, -0.1, 0.3), 0.7
    frame_id, vx, vy, vz, yaw_rate = setpoint_fields(command, frame, yaw)
    assert frame_id == {"body_offset_ned": 9, "local_ned": 1}[frame] and yaw_rate == -0.3
    back = command_from_setpoint(frame_id, (vx, vy, vz), yaw_rate, yaw)
    assert back.linear == pytest.approx(command.linear) and back.yaw_rate_radps == pytest.approx(0.3)


def _estimate(position, yaw=0.0):
    return StateEstimate(0.0, np.asarray(position, float), np.zeros(3), yaw_rotation(yaw))


def test_speed_limit_and_geofence_limit_commands():
    config = FailsafeConfig(max_speed_mps=1.0, max_yaw_rate_radps=0.5,
                            geofence=Geofence((-1, -1, 0), (1, 5, 2), lookahead_s=0.5))
    limited, reasons = limit_command(config, VelocityCommand(3.0, 4.0, 0.0, -2.0), None)
    assert limited.speed_mps == pytest.approx(1.0) and limited.yaw_rate_radps == -0.5
    assert reasons == [FailsafeReason.SPEED_LIMITED]
    # At x = 0.9 facing +y (yaw 90°): body -y is world +x, which would leave the box; forward stays.
    limited, reasons = limit_command(config, VelocityCommand(0.5, -0.5, 0.0), _estimate([0.9, 0, 1], math.pi / 2))
    assert reasons == [FailsafeReason.GEOFENCE_LIMITED]
    assert limited.linear == pytest.approx([0.5, 0.0, 0.0], abs=1e-12)
    assert limit_command(config, VelocityCommand(0.5), _estimate([0, 0, 1]))[1] == []


def test_watchdogs_and_latch_escalate():
    config = FailsafeConfig(interrupt_hover_s=0.5)
    assert watchdog_reason(config, 10.0, 9.8, 9.8) is None
    assert watchdog_reason(config, 10.0, 9.6, 9.9) is FailsafeReason.STALE_STATE
    assert watchdog_reason(config, 10.0, 8.5, 8.9) is FailsafeReason.LINK_LOST
    latch = FailsafeLatch(config)
    assert latch.trigger(FailsafeReason.STALE_STATE, 1.0) is not None and not latch.land_due(5.0)
    assert latch.trigger(FailsafeReason.STALE_STATE, 1.1) is None
    latch.trigger(FailsafeReason.INTERRUPTED, 2.0)
    assert not latch.land_due(2.4) and latch.land_due(2.5)
    assert [e.reason for e in latch.events] == [FailsafeReason.STALE_STATE, FailsafeReason.INTERRUPTED]
    assert FailsafeReason.LINK_LOST.ends_flight and not FailsafeReason.SPEED_LIMITED.ends_flight


def test_first_order_speed_up_distance():
    # From rest to 2 m/s with tau 0.3 s: 2 (t98 - 0.98 tau).
    expected = 2.0 * (-0.3 * math.log(0.02) - 0.98 * 0.3)
    assert first_order_speed_up_distance_m(0.3, 2.0) == pytest.approx(expected)
    assert TelloVehicle().speed_up_distance_m(2.0) == pytest.approx(expected)


def test_dry_run_prints_commands_and_sends_nothing():
    lines = []
    vehicle = TelloVehicle(TelloConfig(address="127.0.0.1"), dry_run=True, echo=lines.append)
    with vehicle:
        vehicle.connect()
        vehicle.launch()
        sent = vehicle.send_velocity(0.3, 0.0, 0.0)
        time.sleep(0.3)
        assert vehicle.state().velocity[0] > 0.1 and vehicle.active_failsafe is None
        vehicle.land()
    assert sent == VelocityCommand(0.3) and vehicle._transport is None
    actions = [line for line in lines if " rc " not in line]
    assert actions == ["tello: connect", "tello: arm", "tello: takeoff height_m=1.0", "tello: enter_velocity_mode",
                       "tello: land"]
    assert "tello: rc 0 10 0 0" in lines


def test_world_velocities_turn_into_the_body_frame():
    vehicle = TelloVehicle(dry_run=True, echo=lambda line: None)
    vehicle._dry_model.yaw_rad = math.pi / 2  # facing +y
    with vehicle:
        vehicle.connect()
        sent = vehicle.send_world_velocity((0.0, 1.0, 0.2), 0.1)
    assert sent.linear == pytest.approx([1.0, 0.0, 0.2], abs=0.01) and sent.yaw_rate_radps == 0.1


def test_dry_run_mavlink_needs_no_link():
    lines = []
    with MavlinkVehicle(MavlinkConfig(autopilot="ardupilot"), dry_run=True, echo=lines.append) as vehicle:
        vehicle.connect()
        vehicle.launch(1.5)
        vehicle.send_velocity(1.0, 0.0, 0.0)
    actions = [line for line in lines if "SET_POSITION_TARGET" not in line]
    assert actions == ["mavlink: connect", "mavlink: enter_velocity_mode", "mavlink: arm",
                       "mavlink: takeoff height_m=1.5"]
    assert any("v=(1.000, 0.000, 0.000) yaw_rate=0.000" in line for line in lines)


def test_ctrl_c_hovers_then_lands():
    lines = []
    vehicle = TelloVehicle(failsafe=FailsafeConfig(interrupt_hover_s=0.1), dry_run=True, echo=lines.append)
    with vehicle:
        vehicle.connect()
        vehicle.send_velocity(0.5, 0.0, 0.0)
        with pytest.raises(KeyboardInterrupt), land_on_interrupt(vehicle, wait_s=2.0):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(2.0)
        assert vehicle.send_velocity(0.5, 0.0, 0.0).is_zero()
    assert vehicle.active_failsafe.reason is FailsafeReason.INTERRUPTED
    assert "tello: rc 0 0 0 0" in lines and lines[-1] == "tello: land failsafe=interrupted"
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_leaving_the_geofence_lands():
    lines = []
    fence = Geofence((-1.0, -1.0, -1.0), (0.1, 1.0, 1.0), lookahead_s=0.0)
    with TelloVehicle(failsafe=FailsafeConfig(geofence=fence), dry_run=True, echo=lines.append) as vehicle:
        vehicle.connect()
        vehicle.send_velocity(1.0, 0.0, 0.0)
        assert vehicle.wait_landed(2.0)
    assert vehicle.active_failsafe.reason is FailsafeReason.GEOFENCE_BREACH
    assert "outside the geofence" in vehicle.active_failsafe.detail
    assert lines[-1] == "tello: land failsafe=geofence_breach"


def test_missing_extras_name_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "djitellopy", None)
    with pytest.raises(MissingExtraError, match="--no-deps"):
        DjitellopyTransport(TelloConfig())
    monkeypatch.setitem(sys.modules, "pymavlink", None)
    with pytest.raises(MissingExtraError, match=r"gapflyt\[mavlink\]"):
        load_mavutil()


class FakeTello:
    """The part of djitellopy's Tello that the transport uses."""

    def __init__(self):
        self.sent, self.state = [], {}

    def send_command_with_return(self, command, timeout):
        self.sent.append(command)
        if command == "command":
            self.state = parse_state(SDK_STATE)
        return "ok"

    def send_command_without_return(self, command):
        self.sent.append(command)

    def get_current_state(self):
        return self.state

    def end(self):
        self.sent.append("<end>")


def test_djitellopy_transport_carries_the_protocol():
    fake, config = FakeTello(), TelloConfig(video_port=None, backend="djitellopy")
    with TelloVehicle(config, transport=DjitellopyTransport(config, tello=fake)) as vehicle:
        vehicle.connect()
        vehicle.send_velocity(0.0, 0.3, 0.0)
        assert vehicle.state().battery_pct == 87
    assert fake.sent[0] == "command" and "rc -10 0 0 0" in fake.sent and fake.sent[-1] == "<end>"


def _pair(config):
    a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    a.bind(("127.0.0.1", 0))
    b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    b.bind(("127.0.0.1", 0))
    b.settimeout(0.5)
    return NetemSocket(a, config), b


def test_netem_delays_and_drops_with_a_seed():
    impaired, plain = _pair(NetemConfig(latency_ms=30.0, jitter_ms=2.0, loss=0.3, seed=4))
    arrivals = {}

    def receive():
        while True:
            try:
                data, _ = plain.recvfrom(64)
            except OSError:
                return
            arrivals[int(data)] = time.monotonic()

    receiver = threading.Thread(target=receive, daemon=True)
    receiver.start()
    try:
        sent = []
        for i in range(100):
            sent.append(time.monotonic())
            impaired.sendto(b"%d" % i, plain.getsockname())
            time.sleep(0.002)
        time.sleep(0.2)
        assert 55 <= len(arrivals) <= 85 and impaired.dropped["out"] == 100 - len(arrivals)
        delays = [arrivals[i] - sent[i] for i in arrivals]
        assert np.median(delays) == pytest.approx(0.030, abs=0.008)
        for _ in range(20):  # the other direction is impaired too
            plain.sendto(b"in", impaired.getsockname())
        time.sleep(0.1)
        received = [impaired.recvfrom(0.2) for _ in range(20 - impaired.dropped["in"])]
        assert all(r is not None and r[0] == b"in" for r in received) and 2 <= impaired.dropped["in"] <= 12
    finally:
        impaired.close()
        plain.close()
        receiver.join(timeout=1.0)
    # The same seed drops and delays the same datagrams.
    config = NetemConfig(latency_ms=5.0, jitter_ms=3.0, loss=0.3, seed=4)
    draws = [[config.delay_s(rng) for _ in range(50)] for rng in (random.Random(8), random.Random(8))]
    assert draws[0] == draws[1] and None in draws[0]
