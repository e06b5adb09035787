"""The real-time loop's parts: the mission frame, the estimate history, the failsafe statuses, the dry run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gapflyt.control.visual_servo import make_visual_servo
from gapflyt.errors import InvalidInputError
from gapflyt.links import FailsafeConfig, FailsafeEvent, FailsafeReason, StateEstimate, TelloVehicle
from gapflyt.links.messages import yaw_rotation
from gapflyt.mission.config import MissionConfig
from gapflyt.mission.state_machine import GapFlytMission
from gapflyt.mission.status import ExitStatus
from gapflyt.runtime import EstimateHistory, MissionFrame, MissionRuntime, RuntimeConfig, failsafe_status
from gapflyt.vehicle.camera_mount import CameraMount
from gapflyt.vehicle.state import VehicleState


def _estimate(t, position, yaw, velocity=(0.0, 0.0, 0.0)):
    return StateEstimate(received_s=t, position=np.asarray(position, float), velocity=np.asarray(velocity, float),
                         rotation=yaw_rotation(yaw))


def test_mission_frame_puts_the_start_heading_on_plus_y_and_inverts_commands():
    start = _estimate(10.0, (1.0, 2.0, 0.8), yaw=0.3)
    frame = MissionFrame(start)
    at_start = frame.state(start)
    np.testing.assert_allclose(at_start.position, 0.0, atol=1e-12)
    np.testing.assert_allclose(at_start.forward_axis, (0.0, 1.0, 0.0), atol=1e-12)
    assert at_start.time_s == 0.0
    # One metre along the start heading in odometry is one metre along +y in the mission frame.
    ahead = _estimate(11.5, np.array([1.0, 2.0, 0.8]) + [math.cos(0.3), math.sin(0.3), 0.0], yaw=0.3)
    np.testing.assert_allclose(frame.state(ahead).position, (0.0, 1.0, 0.0), atol=1e-12)
    assert frame.state(ahead).time_s == pytest.approx(1.5)
    v = np.array([0.4, -1.2, 0.3])
    np.testing.assert_allclose(frame.rotation @ frame.to_odometry(v), v, atol=1e-12)


def test_estimate_history_interpolates_and_never_extrapolates():
    history = EstimateHistory(span_s=1.0)
    assert history.at(0.0) is None
    for t in (0.0, 0.1, 0.2):
        history.add(VehicleState(t, np.array([t, 0.0, 0.0]), np.array([1.0, 0, 0]), np.eye(3), np.zeros(3)))
    history.add(VehicleState(0.1, np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3)))  # older: ignored
    assert len(history) == 3
    assert history.at(0.15).position[0] == pytest.approx(0.15)
    assert history.at(-1.0).time_s == 0.0 and history.at(5.0).time_s == pytest.approx(0.2)
    history.add(VehicleState(2.0, np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3)))
    assert len(history) == 1  # older than the span


@pytest.mark.parametrize(("reason", "status"), [
    (FailsafeReason.STALE_STATE, ExitStatus.STATE_STALE_HOVER),
    (FailsafeReason.LINK_LOST, ExitStatus.LINK_LOST_LANDED),
    (FailsafeReason.GEOFENCE_BREACH, ExitStatus.GEOFENCE_LANDED),
    (FailsafeReason.INTERRUPTED, ExitStatus.INTERRUPTED_LANDED),
])
def test_each_failsafe_has_its_own_exit_status(reason, status):
    assert failsafe_status(FailsafeEvent(reason, 0.0)) is status


def test_command_limits_end_no_flight():
    with pytest.raises(InvalidInputError, match="limits commands"):
        failsafe_status(FailsafeEvent(FailsafeReason.SPEED_LIMITED, 0.0))


def test_runtime_config_names_the_bad_field():
    with pytest.raises(InvalidInputError, match="video_delay_s"):
        RuntimeConfig(video_delay_s=-1.0)


def _mission(vehicle):
    config = MissionConfig(hover_s=0.2, time_limit_s=1.0)
    return GapFlytMission(config, vehicle, CameraMount(), make_visual_servo("cmd_vel", vehicle.mass_kg, 12.0))


@pytest.mark.slow
def test_dry_run_prints_the_mission_commands_and_sends_nothing():
    lines = []
    vehicle = TelloVehicle(dry_run=True, echo=lines.append, failsafe=FailsafeConfig())
    with vehicle:
        result = MissionRuntime(vehicle, _mission(vehicle), RuntimeConfig(after_hover_s=0.1)).run()
    # No camera in a dry run: the mission scans until its time limit, then hovers and lands.
    assert result.status is ExitStatus.TIMEOUT
    assert any(line.startswith("tello: takeoff") for line in lines)
    assert any(line.startswith("tello: rc") and line != "tello: rc 0 0 0 0" for line in lines)  # the scan
    assert lines[-1].startswith("tello: land")
    assert 0.9 <= result.mission_time_s <= 2.5
    assert result.stale_ticks == 0 and result.frames_received == 0
