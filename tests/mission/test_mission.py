"""The whole mission, end to end, on constructed scenes (each takes a few seconds)."""

from __future__ import annotations

import numpy as np
import pytest

from gapflyt.bench.fly import wilson_interval
from gapflyt.mission import ExitStatus, MissionConfig
from gapflyt.sim.flight import FlightScene
from gapflyt.sim.harness import fly_mission
from gapflyt.sim.scene import Scene, Wall, make_scene
from gapflyt.vehicle.airframe import BEBOP2_TX2_BODY
from gapflyt.vehicle.interface import VehicleInterface


def flight(scene, start=(0.0, 0.0, 0.0)):
    return FlightScene(scene, np.asarray(start, float), 0.0, np.zeros(3))


@pytest.mark.slow
def test_easy_scene_is_flown_through():
    scene = make_scene("rectangle", 2.2, 5.0, gap_size_m=(0.7, 0.5), gap_center_m=(0.15, 0.2), seed=1)
    result = fly_mission(flight(scene), MissionConfig(forward_speed_mps=2.0), seed=1)
    assert result.status is ExitStatus.PASSED_THROUGH_GAP, result.summary()
    assert result.min_clearance_m > 0.02
    u, v = result.crossing_point_m
    assert abs(u - 0.15) < 0.06 and abs(v - 0.2) < 0.06
    assert result.positions[-1, 1] > 2.2
    assert result.gap_size is not None and result.gap_size.depth_m == pytest.approx(2.1, rel=0.05)
    assert result.summary()["reason"] == "passed through the gap"


@pytest.mark.slow
def test_no_gap_ends_in_a_safe_abort():
    base = make_scene(seed=2)
    scene = Scene(Wall.facing_camera(2.0, "newsprint"), base.background)
    result = fly_mission(flight(scene), MissionConfig(max_scans=2), seed=2)
    assert result.status is ExitStatus.ABORTED_NO_GAP
    assert result.status.safe
    assert result.scans == 2
    assert result.positions[:, 1].max() < 0.2  # never flew towards the wall
    assert result.min_clearance_m is None


@pytest.mark.slow
def test_gap_smaller_than_the_vehicle_is_refused():
    scene = make_scene("rectangle", 2.0, 5.0, gap_size_m=(0.30, 0.30), seed=3)
    result = fly_mission(flight(scene), seed=3)
    assert result.status is ExitStatus.GAP_TOO_SMALL
    assert result.gap_size is not None and not result.gap_size.fits
    assert result.gap_size.width_m == pytest.approx(0.30, rel=0.15)
    assert result.positions[:, 1].max() < 0.2


def test_wilson_interval():
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and 0.25 < hi < 0.35
    lo, hi = wilson_interval(142, 150)
    assert lo < 142 / 150 < hi and hi - lo < 0.1


@pytest.mark.slow
def test_default_flight_scene_tolerance():
    from gapflyt.sim.flight import (
        default_flight_scene,
        fit_gap_to_tolerance,
        gap_tolerance,
    )

    flight = default_flight_scene()
    assert flight.tolerance_m == pytest.approx(0.9 - 0.382, abs=2e-3)  # the sides are the tight ones
    tight = fit_gap_to_tolerance(flight.scene.gap_polygon, (0.191, 0.060), 0.05)
    assert gap_tolerance(tight, (0.191, 0.060)) == pytest.approx(0.05, abs=1e-3)


@pytest.mark.slow
def test_thrust_and_attitude_policy_flies_through_too():
    scene = make_scene("rectangle", 2.2, 5.0, gap_size_m=(0.7, 0.5), gap_center_m=(-0.1, 0.1), seed=4)
    config = MissionConfig(forward_speed_mps=2.0, control_abstraction="cmd_ctatt")
    result = fly_mission(flight(scene), config, seed=4)
    assert result.status is ExitStatus.PASSED_THROUGH_GAP, result.summary()


@pytest.mark.slow
def test_fast_mission_backs_off_for_its_run_up():
    # Detected from 2.2 m, 4 m/s needs ~3.8 m of acceleration at the 12° tilt
    # limit: the vehicle backs away, still tracking, then crosses at speed.
    scene = make_scene("rectangle", 2.2, 5.0, gap_size_m=(0.7, 0.5), gap_center_m=(0.15, 0.2), seed=1)
    result = fly_mission(flight(scene), MissionConfig(forward_speed_mps=4.0), seed=1)
    assert result.status is ExitStatus.PASSED_THROUGH_GAP, result.summary()
    assert "back off for a run-up" in [p for _, p in result.summary()["phases"]]
    assert result.positions[:, 1].min() < -1.0
    assert result.crossing_speed_mps == pytest.approx(4.0, abs=0.15)
    no_run_up = fly_mission(flight(scene), MissionConfig(forward_speed_mps=4.0, run_up=False), seed=1)
    assert no_run_up.crossing_speed_mps is None or no_run_up.crossing_speed_mps < 3.5


@pytest.mark.parametrize("field, value", [
    ("run_up_margin_m", -0.1), ("max_back_off_m", float("nan")), ("back_off_speed_mps", 0.0),
])
def test_run_up_settings_are_checked(field, value):
    from gapflyt.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match=field):
        MissionConfig(**{field: value})


@pytest.mark.parametrize("field, value", [
    ("forward_speed_mps", 10.5), ("control_abstraction", "cmd_motor_speeds"), ("hover_s", -1.0),
    ("scan_frames", 0), ("scan_frames", 2.0), ("scan_settle_s", float("nan")), ("max_scans", 0),
    ("min_confidence", 1.5), ("fit_margin_m", -0.01), ("align_tolerance_m", 0.0), ("align_frames", 0),
    ("align_timeout_s", -1.0), ("run_up", "yes"), ("commit_distance_m", 0.0), ("lost_frames", 0),
    ("max_redetections", -1), ("hold_s", float("inf")), ("time_limit_s", 0.0), ("max_tilt_deg", 80.0),
    ("detection", "dis-medium"),
])
def test_every_mission_setting_is_checked(field, value):
    from gapflyt.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match=field):
        MissionConfig(**{field: value})


@pytest.mark.parametrize("field, value", [
    ("physics_rate_hz", 20.0), ("noise_sigma", -2.0), ("exposure_s", -0.001), ("readout_s", float("inf")),
])
def test_every_simulation_setting_is_checked(field, value):
    from gapflyt.errors import InvalidInputError
    from gapflyt.sim.settings import SimulationSettings

    with pytest.raises(InvalidInputError, match=field):
        SimulationSettings(**{field: value})


def test_the_mission_config_holds_no_simulator_settings():
    """What the simulator adds lives in SimulationSettings, not in the onboard mission's config."""
    from dataclasses import fields

    from gapflyt.sim.settings import SimulationSettings

    assert not {f.name for f in fields(SimulationSettings)} & {f.name for f in fields(MissionConfig)}


class _FakeVehicle(VehicleInterface):
    """A vehicle interface without any simulator behind it; the autopilot slews in 0.5 s."""

    def __init__(self, control_abstraction="cmd_vel"):
        self._abstraction = control_abstraction

    control_abstraction = property(lambda self: self._abstraction)
    mass_kg = property(lambda self: 0.68)
    body = property(lambda self: BEBOP2_TX2_BODY)

    def speed_up_distance_m(self, speed_mps, from_speed_mps=0.0):
        return 0.25 * (speed_mps + from_speed_mps)


def _estimate(time_s):
    from gapflyt.vehicle.state import VehicleState

    facing_walls = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return VehicleState(time_s, np.zeros(3), np.zeros(3), facing_walls, np.zeros(3))


def test_onboard_mission_runs_on_injected_parts_without_a_simulator():
    from gapflyt.control.visual_servo import VisualServoVelocityPID
    from gapflyt.mission import GapFlytMission, MissionPhase
    from gapflyt.vehicle.camera_mount import CameraMount

    config = MissionConfig(hover_s=0.3, scan_settle_s=0.4, forward_speed_mps=2.0)
    mission = GapFlytMission(config, _FakeVehicle(), CameraMount(), VisualServoVelocityPID())
    assert mission.run_up_distance_m == pytest.approx(0.5 + 0.4 - 0.25)  # from the vehicle interface
    mission.update(_estimate(0.0))
    np.testing.assert_array_equal(mission.command["cmd_v"], np.zeros(3))
    assert mission.phase is MissionPhase.HOVER and not mission.wants_frame and mission.status is None
    mission.update(_estimate(0.3))
    assert mission.phase is MissionPhase.SCAN and mission.scans == 1
    np.testing.assert_allclose(mission.command["cmd_v"], [0.3 / np.sqrt(2), 0.0, 0.3 / np.sqrt(2)])
    assert not mission.wants_frame  # the attitude settles first
    mission.update(_estimate(0.75))
    assert mission.wants_frame


def test_onboard_mission_refuses_mismatched_parts():
    from gapflyt.control.visual_servo import VisualServoVelocityPID
    from gapflyt.errors import InvalidInputError
    from gapflyt.mission import GapFlytMission
    from gapflyt.vehicle.camera_mount import CameraMount

    with pytest.raises(InvalidInputError, match="cmd_ctatt"):
        GapFlytMission(MissionConfig(), _FakeVehicle("cmd_ctatt"), CameraMount(), VisualServoVelocityPID())
    with pytest.raises(InvalidInputError, match="vehicle"):
        GapFlytMission(MissionConfig(), object(), CameraMount(), VisualServoVelocityPID())


@pytest.mark.slow
def test_onboard_code_loads_without_the_simulator():
    import subprocess
    import sys

    code = ("import sys, gapflyt.mission, gapflyt.control, gapflyt.vehicle; "
            "bad = [m for m in sys.modules if m.split('.')[:2] in (['gapflyt', 'sim'], ['gapflyt', 'bench'])]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_derotation_undoes_a_pure_rotation():
    from gapflyt.geometry.camera import PinholeCamera, rotation_about_axis
    from gapflyt.geometry.derotation import derotate, derotation_homography

    camera = PinholeCamera.from_hfov(96, 64, 70.0)
    level = np.eye(3)
    image = np.random.default_rng(0).integers(0, 255, (64, 96), dtype=np.uint8)
    same, h = derotate(image, camera, level, level)
    np.testing.assert_allclose(h, np.eye(3), atol=1e-12)
    np.testing.assert_array_equal(same, image)
    # A yaw of the camera (about its y axis) moves the principal point by f tan(angle).
    yawed = rotation_about_axis((0.0, 1.0, 0.0), 5.0)
    h = derotation_homography(camera, yawed, level)
    centre = h @ np.array([camera.cx, camera.cy, 1.0])
    assert abs(centre[0] / centre[2] - camera.cx) == pytest.approx(camera.fx * np.tan(np.radians(5.0)), rel=1e-9)
