"""The Tello client against its loopback peer, in a real process over 127.0.0.1."""

from __future__ import annotations

import time

import numpy as np
import pytest

from gapflyt.links import CommandRefusedError, FailsafeReason, LinkState, LinkTimeoutError, NetemConfig
from gapflyt.links.tello_protocol import velocity_to_sticks

from .conftest import wait_for

#: Real peer processes on loopback with timed waits: end-to-end, so marked slow.
pytestmark = pytest.mark.slow


def test_handshake_takeoff_and_state(tello_link):
    peer, vehicle = tello_link()
    vehicle.connect()
    commands = [r[2][0] for r in peer.records(kinds=("command",))]
    assert commands[0] == "command" and commands[1].startswith("port ")
    assert vehicle.link_state is LinkState.OK
    estimate = vehicle.state()
    assert estimate.battery_pct == 87 and estimate.position == pytest.approx([0.0, 0.0, 0.0])
    vehicle.launch()
    assert vehicle.state().position[2] == pytest.approx(0.5, abs=0.05)
    vehicle.land()
    assert "land" in [r[2][0] for r in peer.records(kinds=("command",))]


def test_sticks_arrive_at_the_rate_and_values_sent(tello_link):
    peer, vehicle = tello_link()
    vehicle.connect()
    vehicle.launch()
    vehicle.send_velocity(0.3, -0.3, 0.15, 0.2)
    start = time.monotonic()
    time.sleep(0.6)
    rc = [r for r in peer.records(kinds=("rc",)) if r[0] > start + 0.05]
    assert all(r[2] == (10, 10, 5, -11) for r in rc)
    span = rc[-1][0] - rc[0][0]
    assert (len(rc) - 1) / span >= 20.0
    # The peer flies the sticks; the state reports them back (dm/s resolution).
    assert vehicle.state().velocity == pytest.approx([0.3, -0.3, 0.15], abs=0.11)
    c = vehicle.config
    assert velocity_to_sticks(vehicle.sent_commands()[-1][1], c.stick_gain_pct_per_mps, c.yaw_gain_pct_per_radps,
                              c.stick_limit_pct) == (10, 10, 5, -11)


def test_a_takeoff_whose_answer_was_lost_is_known_by_the_height_it_flies_at(tello_link):
    # The peer takes off but its "ok" is lost; the repeat is refused by the flying Tello ("error").
    peer, vehicle = tello_link(peer_kwargs={"mute": ("takeoff",)}, client_kwargs={"takeoff_timeout_s": 1.0})
    vehicle.connect()
    vehicle.takeoff()
    assert [r[2][0] for r in peer.records(kinds=("command",))].count("takeoff") == 2
    assert vehicle.state().position[2] == pytest.approx(0.5, abs=0.05)


def test_refused_and_unanswered_commands_are_reported(tello_link):
    _, vehicle = tello_link(peer_kwargs={"refuse": ("takeoff",)})
    vehicle.connect()
    with pytest.raises(CommandRefusedError, match="takeoff"):
        vehicle.takeoff()
    _, silent = tello_link(peer_kwargs={"silent": ("command",)}, client_kwargs={"retries": 0})
    silent.stream = type(silent.stream)(connect_timeout_s=0.3)
    with pytest.raises(LinkTimeoutError, match="'command'"):
        silent.connect()


def test_stale_state_hovers_within_half_a_second(tello_link):
    peer, vehicle = tello_link()
    vehicle.connect()
    vehicle.launch()
    vehicle.send_velocity(0.6, 0.0, 0.0)
    time.sleep(0.2)
    paused = peer.request("pause_state")
    assert wait_for(lambda: vehicle.active_failsafe, 1.0).reason is FailsafeReason.STALE_STATE
    time.sleep(0.2)
    hover = [r for r in peer.records(kinds=("rc",)) if r[0] > paused and r[2] == (0, 0, 0, 0)]
    assert hover and hover[0][0] - paused < 0.5
    assert vehicle.link_state is LinkState.STALE_STATE
    assert vehicle.send_velocity(0.6, 0.0, 0.0).is_zero()


def test_lost_link_lands(tello_link):
    peer, vehicle = tello_link()
    vehicle.connect()
    vehicle.launch()
    vehicle.send_velocity(0.4, 0.0, 0.0)
    muted = peer.request("mute")
    assert vehicle.wait_landed(2.0)
    land = wait_for(lambda: [r[0] for r in peer.records(kinds=("command",)) if r[0] > muted and r[2] == ("land",)])
    # 1 s after the last datagram, which came just before the mute.
    assert land and 0.9 <= land[0] - muted < 1.5
    assert [e.reason for e in vehicle.failsafe_events] == [FailsafeReason.STALE_STATE, FailsafeReason.LINK_LOST]
    assert vehicle.link_state is LinkState.LOST


def test_video_frames_arrive_decoded(tello_link):
    peer, vehicle = tello_link(video=True)
    vehicle.connect()
    frame = wait_for(vehicle.latest_frame, 5.0)
    assert frame is not None and frame.image.shape == (48, 64, 3) and frame.image.dtype == np.uint8
    assert "streamon" in [r[2][0] for r in peer.records(kinds=("command",))]


def test_latency_and_loss_are_applied(tello_link):
    peer, vehicle = tello_link()
    vehicle.connect()
    vehicle.launch()
    peer.request("netem", config=NetemConfig(latency_ms=40.0, jitter_ms=2.0, loss=0.2, seed=1))
    # Distinct forward sticks, one command each, so that each arrival matches its send.
    for k in range(1, 31):
        vehicle.send_velocity(0.03 * k, 0.0, 0.0)
        time.sleep(0.01)
    time.sleep(0.2)
    sent = {}
    for t, command in vehicle.sent_commands():
        sent.setdefault(round(command.vx_mps / 0.03), t)
    arrived = {}
    for t, _, sticks in peer.records(kinds=("rc",)):
        arrived.setdefault(sticks[1], t)
    delays = [arrived[k] - sent[k] for k in range(1, 31) if k in arrived]
    assert np.median(delays) == pytest.approx(0.040, abs=0.012)
    assert 15 <= len(delays) <= 29  # about 20 % of the single datagrams lost
