"""The simulated Bebop 2: hover, velocity following, attitude commands, camera extrinsics."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import Pose
from gapflyt.sim.dynamics import R_WORLD_FROM_SIM, Quadrotor
from gapflyt.vehicle.airframe import BEBOP2_TX2_BODY, BEBOP2_TX2_MASS_KG
from gapflyt.vehicle.camera_mount import CameraMount, camera_rotation


def fly(vehicle, command, seconds):
    state = vehicle.state
    for _ in range(int(round(seconds / vehicle.dt))):
        state = vehicle.step(command)
    return state


def test_parameters_follow_the_paper():
    assert BEBOP2_TX2_MASS_KG == pytest.approx(0.680)
    assert BEBOP2_TX2_BODY.semi_axes_m == pytest.approx((0.164, 0.191, 0.060))
    assert BEBOP2_TX2_BODY.width_m == pytest.approx(0.382)


def test_hovers_in_place_facing_the_walls():
    vehicle = Quadrotor()
    vehicle.reset([0.2, -0.1, 0.3])
    state = fly(vehicle, {"cmd_v": np.zeros(3)}, 1.0)
    assert np.linalg.norm(state.position - [0.2, -0.1, 0.3]) < 0.01
    assert state.tilt_deg < 0.5
    np.testing.assert_allclose(state.forward_axis, [0.0, 1.0, 0.0], atol=1e-3)


def test_follows_a_velocity_command_in_the_world_frame():
    vehicle = Quadrotor()
    vehicle.reset(np.zeros(3))
    command = np.array([0.4, 1.5, -0.3])
    state = fly(vehicle, {"cmd_v": command}, 2.5)
    np.testing.assert_allclose(state.velocity, command, atol=0.1)
    heading = state.forward_axis[:2] / np.linalg.norm(state.forward_axis[:2])
    assert np.degrees(np.arccos(heading[1])) < 0.5  # cmd_vel holds the heading (yaw) on the walls
    assert state.position[1] > 2.0


def test_velocity_setpoint_is_acceleration_limited():
    vehicle = Quadrotor(max_tilt_deg=10.0)
    vehicle.reset(np.zeros(3))
    fly(vehicle, {"cmd_v": np.array([0.0, 5.0, 0.0])}, 0.5)
    assert vehicle.velocity_setpoint[1] <= 9.81 * np.tan(np.radians(10.0)) * 0.5 + 1e-9


def test_thrust_and_attitude_commands_hover():
    vehicle = Quadrotor(control_abstraction="cmd_ctatt")
    vehicle.reset(np.zeros(3))
    level = Rotation.from_matrix(R_WORLD_FROM_SIM).as_quat()  # facing +y
    state = fly(vehicle, {"cmd_thrust": BEBOP2_TX2_MASS_KG * 9.81, "cmd_q": level}, 1.0)
    assert np.linalg.norm(state.position) < 0.02
    assert state.tilt_deg < 0.5


def test_camera_extrinsics_match_the_renderer_convention():
    mount = CameraMount(rotation_body_camera=camera_rotation(0.0))
    vehicle = Quadrotor()
    pose = mount.pose_of(vehicle.reset([0.0, 0.0, 1.0]))
    expected = Pose.looking_forward([0.0, 0.10, 1.0])
    np.testing.assert_allclose(pose.position, expected.position, atol=1e-12)
    np.testing.assert_allclose(pose.rotation, expected.rotation, atol=1e-12)
    tilted = CameraMount().pose_of(vehicle.state)
    np.testing.assert_allclose(tilted.rotation, Pose.looking_forward([0, 0, 0], pitch_deg=8.0).rotation, atol=1e-12)


def test_bad_commands_are_refused():
    vehicle = Quadrotor()
    with pytest.raises(InvalidInputError, match="reset"):
        vehicle.step({"cmd_v": np.zeros(3)})
    vehicle.reset(np.zeros(3))
    with pytest.raises(InvalidInputError, match="cmd_v"):
        vehicle.step({"cmd_thrust": 1.0})
    with pytest.raises(InvalidInputError, match="control_abstraction"):
        Quadrotor(control_abstraction="cmd_motor_speeds")


def test_speed_up_distance_matches_the_flown_distance():
    vehicle = Quadrotor(max_tilt_deg=12.0)
    predicted = vehicle.speed_up_distance_m(4.0)
    # Acceleration-limited slew: close to v^2 / (2 g tan(tilt)).
    assert predicted == pytest.approx(4.0**2 / (2 * 9.81 * np.tan(np.radians(12.0))), rel=0.1)
    assert vehicle.speed_up_distance_m(0.0, -1.0) < 0  # stopping a back-off drifts further back
    vehicle.reset(np.zeros(3))
    state = vehicle.state
    while state.velocity[1] < 0.97 * 4.0:
        state = vehicle.step({"cmd_v": np.array([0.0, 4.0, 0.0])})
        assert state.time_s < 5.0
    # The vehicle lags its set-point a little: the mission's 0.4 m margin covers it.
    assert 0.8 * predicted < state.position[1] < predicted + 0.4
    with pytest.raises(InvalidInputError, match="reached_fraction"):
        vehicle.speed_up_distance_m(1.0, reached_fraction=1.0)


@pytest.mark.slow
def test_autopilot_holds_the_commanded_speed_against_drag():
    # rotorpy's velocity loop alone is proportional and lags by ~0.2 m/s at 4 m/s.
    for gain, tolerance in ((2.0, 0.03), (0.0, None)):
        vehicle = Quadrotor(velocity_integral_gain_per_s=gain)
        vehicle.reset(np.zeros(3))
        state = fly(vehicle, {"cmd_v": np.array([0.0, 4.0, 0.0])}, 5.0)
        if tolerance is None:
            assert state.velocity[1] < 3.95
        else:
            assert state.velocity[1] == pytest.approx(4.0, abs=tolerance)


def _sideways_state(speed_mps):
    from gapflyt.vehicle.state import VehicleState

    # Level, facing the walls (+y), flying right (+x) at `speed_mps`.
    return VehicleState(0.5, np.zeros(3), np.array([speed_mps, 0.0, 0.0]), R_WORLD_FROM_SIM.copy(), np.zeros(3))


def _left_edge_px(mask, rows):
    return np.mean([np.flatnonzero(mask[r])[0] for r in rows])


def test_rolling_shutter_slants_vertical_edges():
    from gapflyt.sim.render import Effects
    from gapflyt.sim.scene import make_scene
    from gapflyt.sim.sensors import OnboardCamera

    scene = make_scene("rectangle", 2.0, 5.0, gap_size_m=(0.6, 0.4), seed=0)
    mount = CameraMount(rotation_body_camera=camera_rotation(0.0))
    state = _sideways_state(3.0)
    _, global_shutter = OnboardCamera(scene, mount, Effects(), seed=0).capture(state)
    _, rolling = OnboardCamera(scene, mount, Effects(), seed=0, readout_s=0.030).capture(state)
    rows = np.flatnonzero(global_shutter.gap_mask.any(axis=1))
    top, bottom = rows[2:6], rows[-6:-2]
    assert abs(_left_edge_px(global_shutter.gap_mask, top) - _left_edge_px(global_shutter.gap_mask, bottom)) < 0.6
    # Earlier rows see the camera further left, so the gap further right:
    # 3 m/s x 30 ms x f / Z = 0.09 m x 411 px / 1.9 m over the whole height.
    f, depth = mount.camera.fx, 2.0 - 0.10
    expected = 3.0 * 0.030 * f / depth * (bottom.mean() - top.mean()) / (mount.camera.height - 1)
    slant = _left_edge_px(rolling.gap_mask, top) - _left_edge_px(rolling.gap_mask, bottom)
    assert slant == pytest.approx(expected, abs=1.5)
    # Row r ends its exposure readout (1 - r / (H - 1)) before the frame's time (the last row at it).
    r = rows[-3:]
    lag_s = 0.030 * (1.0 - r.mean() / (mount.camera.height - 1))
    offset = _left_edge_px(rolling.gap_mask, r) - _left_edge_px(global_shutter.gap_mask, r)
    assert offset == pytest.approx(3.0 * lag_s * f / depth, abs=1.5)


def test_motion_blur_smears_along_the_motion():
    from gapflyt.sim.render import Effects
    from gapflyt.sim.scene import make_scene
    from gapflyt.sim.sensors import OnboardCamera

    scene = make_scene("rectangle", 2.0, 5.0, gap_size_m=(0.6, 0.4), seed=0)
    state = _sideways_state(3.0)
    sharp = OnboardCamera(scene, effects=Effects(), seed=0).capture(state)[0].image.astype(float).mean(axis=2)
    blurred = OnboardCamera(scene, effects=Effects(), seed=0, exposure_s=0.010).capture(state)[0].image
    blurred = blurred.astype(float).mean(axis=2)
    # 3 m/s x 10 ms = 3 cm, about 6 px at 2 m: horizontal detail goes, vertical stays.
    def energy(img, axis):
        return float(np.mean(np.diff(img, axis=axis) ** 2))
    assert energy(blurred, 1) < 0.3 * energy(sharp, 1)
    assert energy(blurred, 0) > 0.6 * energy(sharp, 0)
    with pytest.raises(InvalidInputError, match="exposure_s"):
        OnboardCamera(scene, exposure_s=-1.0)


def test_run_up_and_camera_inputs_are_checked():
    from gapflyt.sim.scene import make_scene
    from gapflyt.sim.sensors import OnboardCamera

    vehicle = Quadrotor()
    with pytest.raises(InvalidInputError, match="finite"):
        vehicle.speed_up_distance_m(float("nan"))
    with pytest.raises(InvalidInputError, match="velocity_integral_gain_per_s"):
        Quadrotor(velocity_integral_gain_per_s=-1.0)
    scene = make_scene(seed=0)
    with pytest.raises(InvalidInputError, match="readout_s"):
        OnboardCamera(scene, readout_s=float("nan"))
    with pytest.raises(InvalidInputError, match="blur_samples"):
        OnboardCamera(scene, exposure_s=0.004, blur_samples=0)
    with pytest.raises(InvalidInputError, match="scene"):
        OnboardCamera("not a scene")


def test_camera_keeps_the_ground_truth_apart_from_the_frame():
    from dataclasses import fields

    from gapflyt.sim.render import Effects
    from gapflyt.sim.scene import make_scene
    from gapflyt.sim.sensors import OnboardCamera
    from gapflyt.vehicle.camera_mount import CameraFrame

    assert [f.name for f in fields(CameraFrame)] == ["index", "time_s", "image"]
    scene = make_scene("rectangle", 2.0, 5.0, gap_size_m=(0.6, 0.4), seed=0)
    camera = OnboardCamera(scene, effects=Effects(), seed=0)
    state = _sideways_state(0.0)
    frame, truth = camera.capture(state)
    assert frame.index == truth.index == 0 and frame.time_s == state.time_s
    assert truth.gap_mask.dtype == bool and truth.gap_mask.shape == frame.image.shape[:2] and truth.gap_mask.any()
    np.testing.assert_allclose(truth.pose.position, CameraMount().pose_of(state).position)
    assert camera.capture(state)[0].index == 1


def test_quadrotor_interface_passes_on_what_the_flight_code_may_know():
    from gapflyt.sim.dynamics import QuadrotorInterface
    from gapflyt.vehicle.interface import VehicleInterface

    vehicle = Quadrotor(control_abstraction="cmd_ctatt")
    interface = QuadrotorInterface(vehicle)
    assert isinstance(interface, VehicleInterface)
    assert interface.control_abstraction == "cmd_ctatt" and interface.mass_kg == pytest.approx(BEBOP2_TX2_MASS_KG)
    assert interface.body is BEBOP2_TX2_BODY
    assert interface.speed_up_distance_m(2.0) == vehicle.speed_up_distance_m(2.0)
    assert not hasattr(interface, "state")
    with pytest.raises(NotImplementedError):
        VehicleInterface().speed_up_distance_m(1.0)
    with pytest.raises(InvalidInputError, match="quadrotor"):
        QuadrotorInterface("bebop")
