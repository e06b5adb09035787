"""The MAVLink client against its loopback autopilot, in a real process over 127.0.0.1."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from gapflyt.links import CommandRefusedError, FailsafeReason, LinkState, LinkTimeoutError, NetemConfig
from gapflyt.links.mavlink_protocol import VELOCITY_TYPE_MASK

from .conftest import wait_for

#: Real peer processes on loopback with timed waits: end-to-end, so marked slow.
pytestmark = pytest.mark.slow

ARM, TAKEOFF, LAND, SET_MODE = 400, 22, 21, 176


def command_ids(peer):
    return [r[2][0] for r in peer.records(kinds=("command_long",))]


@pytest.mark.parametrize("autopilot, order", [("px4", [ARM, TAKEOFF, SET_MODE]), ("ardupilot", [SET_MODE, ARM, TAKEOFF])])
def test_handshake_and_mode_switch(mavlink_link, autopilot, order):
    peer, vehicle = mavlink_link(autopilot)
    vehicle.connect()
    assert vehicle.vehicle_heartbeat.autopilot == {"px4": 12, "ardupilot": 3}[autopilot]
    assert wait_for(lambda: peer.records(kinds=("heartbeat",)))[0][2] == (18, 8)  # ONBOARD_CONTROLLER, INVALID
    vehicle.launch(0.5)
    assert command_ids(peer) == order
    # The take-off counts as done at 90 % of the height; the autopilot finishes it, then follows set-points.
    assert wait_for(lambda: peer.request("vehicle")["mode"] == "velocity", 2.0)
    if autopilot == "px4":
        set_mode = peer.records(kinds=("command_long",))[-1][2]
        assert set_mode[2:4] == (1.0, 6.0)  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4 OFFBOARD
        assert math.isnan(peer.records(kinds=("command_long",))[1][2][8])  # take-off altitude: PX4's own
    else:
        assert peer.records(kinds=("command_long",))[-1][2][8] == pytest.approx(0.5)


def test_setpoints_arrive_at_the_rate_and_values_sent_and_state_follows(mavlink_link):
    peer, vehicle = mavlink_link()
    vehicle.connect()
    vehicle.launch(0.5)
    vehicle.send_velocity(0.5, 0.2, -0.1, 0.3)
    start = time.monotonic()
    time.sleep(0.8)
    setpoints = [r for r in peer.records(kinds=("setpoint",)) if r[0] > start + 0.05]
    frame, vx, vy, vz, yaw_rate, mask = setpoints[-1][2]
    assert (frame, mask) == (9, VELOCITY_TYPE_MASK)  # MAV_FRAME_BODY_OFFSET_NED, velocity and yaw rate only
    assert (vx, vy, vz, yaw_rate) == pytest.approx((0.5, -0.2, 0.1, -0.3))
    assert (len(setpoints) - 1) / (setpoints[-1][0] - setpoints[0][0]) >= 20.0
    truth, estimate = peer.request("vehicle"), vehicle.state()
    assert estimate.position == pytest.approx(truth["position"], abs=0.05)
    assert estimate.velocity == pytest.approx(truth["velocity"], abs=0.05)
    assert np.linalg.norm(estimate.velocity[:2]) == pytest.approx(math.hypot(0.5, 0.2), abs=0.1)
    assert estimate.rotation.T @ estimate.rotation == pytest.approx(np.eye(3), abs=1e-9)
    assert estimate.yaw_rad > 0.1  # counter-clockwise yaw rate turned it left


def test_refused_and_unanswered_acks_are_reported(mavlink_link):
    _, vehicle = mavlink_link(peer_kwargs={"refuse": (ARM,)})
    vehicle.connect()
    with pytest.raises(CommandRefusedError, match="MAV_CMD_COMPONENT_ARM_DISARM: MAV_RESULT_DENIED"):
        vehicle.arm()
    _, silent = mavlink_link(peer_kwargs={"silent": (TAKEOFF,)}, client_kwargs={"retries": 0})
    silent.connect()
    silent.arm()
    with pytest.raises(LinkTimeoutError, match="MAV_CMD_NAV_TAKEOFF"):
        silent.takeoff(0.5)


def test_stale_state_hovers_and_lost_link_lands(mavlink_link):
    peer, vehicle = mavlink_link()
    vehicle.connect()
    vehicle.launch(0.5)
    vehicle.send_velocity(0.6, 0.0, 0.0)
    time.sleep(0.2)
    paused = peer.request("pause_state")
    assert wait_for(lambda: vehicle.active_failsafe, 1.0).reason is FailsafeReason.STALE_STATE
    time.sleep(0.1)
    hover = [r for r in peer.records(kinds=("setpoint",)) if r[0] > paused and r[2][1:5] == (0.0, 0.0, 0.0, 0.0)]
    assert hover and hover[0][0] - paused < 0.5
    # The heartbeats still come: the link is up, only the state is stale.
    time.sleep(0.9)
    assert vehicle.link_state is LinkState.STALE_STATE and not vehicle.wait_landed(0.0)
    muted = peer.request("mute")
    assert vehicle.wait_landed(2.0)
    land = wait_for(lambda: [r[0] for r in peer.records(kinds=("command_long",)) if r[0] > muted and r[2][0] == LAND])
    assert land and land[0] - muted < 1.5
    assert [e.reason for e in vehicle.failsafe_events] == [FailsafeReason.STALE_STATE, FailsafeReason.LINK_LOST]


def test_latency_is_applied(mavlink_link):
    peer, vehicle = mavlink_link()
    vehicle.connect()
    peer.request("netem", config=NetemConfig(latency_ms=30.0, seed=2))
    for k in range(1, 21):
        vehicle.send_velocity(0.05 * k, 0.0, 0.0)
        time.sleep(0.01)
    time.sleep(0.2)
    sent, arrived = {}, {}
    for t, command in vehicle.sent_commands():
        sent.setdefault(round(command.vx_mps / 0.05), t)
    for t, _, values in peer.records(kinds=("setpoint",)):
        arrived.setdefault(round(values[1] / 0.05), t)
    delays = [arrived[k] - sent[k] for k in range(1, 21) if k in arrived]
    assert len(delays) == 20 and np.median(delays) == pytest.approx(0.030, abs=0.01)


def test_a_retransmitted_command_gets_its_first_answer_again(mavlink_link):
    # A take-off whose ACK was lost is sent again with confirmation 1: the autopilot, already climbing,
    # answers it ACCEPTED again (the command protocol), not TEMPORARILY_REJECTED (taken as a new take-off).
    peer, vehicle = mavlink_link()
    vehicle.connect()
    vehicle.arm()
    accepted = 0
    for confirmation in (0, 1):
        vehicle._send_command_long(TAKEOFF, confirmation, ())
        ack = vehicle._acks.get(timeout=2.0)
        while ack.command != TAKEOFF:
            ack = vehicle._acks.get(timeout=2.0)
        accepted += ack.result == 0  # MAV_RESULT_ACCEPTED
    assert accepted == 2
    assert wait_for(lambda: peer.request("vehicle")["mode"] in ("takeoff", "hold"), 2.0)
    # A new take-off (confirmation 0) while airborne is still refused.
    vehicle._send_command_long(TAKEOFF, 0, ())
    ack = vehicle._acks.get(timeout=2.0)
    assert ack.command == TAKEOFF and ack.result == 1  # MAV_RESULT_TEMPORARILY_REJECTED
