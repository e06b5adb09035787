"""Fixtures for link tests: a loopback peer in its own process and a client beside it, both cleaned up.

Everything binds 127.0.0.1 with ephemeral ports; every wait is bounded.
"""

from __future__ import annotations

import functools
import time

import pytest

from gapflyt.hil.hooks import TestPattern
from gapflyt.hil.mavlink_peer import MavlinkPeerConfig
from gapflyt.hil.peer_base import PeerConfig
from gapflyt.hil.peer_process import PeerProcess
from gapflyt.hil.tello_peer import TelloPeerConfig
from gapflyt.links import MavlinkConfig, MavlinkVehicle, StreamConfig, TelloConfig, TelloVehicle

#: A quick take-off, so that tests fly soon.
FAST_TAKEOFF = {"takeoff_height_m": 0.5, "climb_speed_mps": 2.0}
STREAM = StreamConfig(connect_timeout_s=5.0, command_timeout_s=1.0)


def wait_for(predicate, timeout_s: float = 3.0, step_s: float = 0.01):
    """Poll `predicate` until it is truthy (returned) or `timeout_s` passes (None)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(step_s)
    return None


@pytest.fixture
def tello_link():
    """``make(peer_config_kwargs, client_config_kwargs, video=False) -> (peer, vehicle)``."""
    made = []

    def make(peer_kwargs=None, client_kwargs=None, peer_settings=None, video=False, failsafe=None):
        settings = {**FAST_TAKEOFF, "video_rate_hz": 15.0 if video else 0.0, **(peer_settings or {})}
        config = TelloPeerConfig(peer=PeerConfig(**settings), **(peer_kwargs or {}))
        peer = PeerProcess("tello", config, renderer_factory=functools.partial(TestPattern, 64, 48) if video else None)
        made.append(peer)
        peer.start()
        client = {"address": "127.0.0.1", "local_host": "127.0.0.1", "command_port": peer.ports["command"],
                  "state_port": 0, "video_port": 0 if video else None, "takeoff_timeout_s": 3.0,
                  **(client_kwargs or {})}
        vehicle = TelloVehicle(TelloConfig(**client), STREAM, failsafe)
        made.append(vehicle)
        return peer, vehicle

    yield make
    for thing in reversed(made):
        thing.close() if isinstance(thing, TelloVehicle) else thing.stop()


@pytest.fixture
def mavlink_link():
    """``make(autopilot, peer_kwargs) -> (peer, vehicle)``; the vehicle's port is open, not yet connected."""
    made = []

    def make(autopilot="px4", peer_kwargs=None, peer_settings=None, client_kwargs=None, failsafe=None):
        vehicle = MavlinkVehicle(MavlinkConfig(url="udpin:127.0.0.1:0", autopilot=autopilot, **(client_kwargs or {})),
                                 STREAM, failsafe)
        made.append(vehicle)
        port = vehicle.open_port()[1]
        settings = {**FAST_TAKEOFF, "setpoint_timeout_s": 0.5, **(peer_settings or {})}
        config = MavlinkPeerConfig(client_port=port, autopilot=autopilot, peer=PeerConfig(**settings),
                                   **(peer_kwargs or {}))
        peer = PeerProcess("mavlink", config)
        made.append(peer)
        peer.start()
        return peer, vehicle

    yield make
    for thing in reversed(made):
        thing.close() if isinstance(thing, MavlinkVehicle) else thing.stop()
