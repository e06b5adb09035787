"""The whole mission, end to end, on constructed scenes (each takes a few seconds)."""

from __future__ import annotations

import numpy as np
import pytest

from gapflyt.bench.fly import wilson_interval
from gapflyt.mission import ExitStatus, MissionConfig
from gapflyt.sim.flight import FlightScene
from gapflyt.sim.harness import fly_mission
from gapflyt.sim.scene import Scene, Wall, make_scene


def flight(scene, start=(0.0, 0.0, 0.0)):
    return FlightScene(scene, np.asarray(start, float), 0.0, np.zeros(3))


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


def test_no_gap_ends_in_a_safe_abort():
    base = make_scene(seed=2)
    scene = Scene(Wall.facing_camera(2.0, "newsprint"), base.background)
    result = fly_mission(flight(scene), MissionConfig(max_scans=2), seed=2)
    assert result.status is ExitStatus.ABORTED_NO_GAP
    assert result.status.safe
    assert result.scans == 2
    assert result.positions[:, 1].max() < 0.2  # never flew towards the wall
    assert result.min_clearance_m is None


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


def test_thrust_and_attitude_policy_flies_through_too():
    scene = make_scene("rectangle", 2.2, 5.0, gap_size_m=(0.7, 0.5), gap_center_m=(-0.1, 0.1), seed=4)
    config = MissionConfig(forward_speed_mps=2.0, control_abstraction="cmd_ctatt")
    result = fly_mission(flight(scene), config, seed=4)
    assert result.status is ExitStatus.PASSED_THROUGH_GAP, result.summary()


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
    ("exposure_s", -0.001), ("readout_s", float("inf")),
])
def test_run_up_and_camera_settings_are_checked(field, value):
    from gapflyt.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match=field):
        MissionConfig(**{field: value})
