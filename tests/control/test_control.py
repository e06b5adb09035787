"""The controllers: the scalar PID and the two visual servos (GapFlyt Sec. III-C)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gapflyt.constants import GRAVITY_MPS2
from gapflyt.control import (
    PID,
    Observation,
    ServoTarget,
    VisualServoAttitudePID,
    VisualServoVelocityPID,
    make_visual_servo,
)
from gapflyt.errors import InvalidInputError
from gapflyt.vehicle.airframe import BEBOP2_TX2_MASS_KG
from gapflyt.vehicle.state import VehicleState

#: Body-to-world rotation of a level vehicle facing the walls: body x (forward) along world +y, body y (left) along -x.
FACING_WALLS = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
RIGHT, FORWARD, UP = np.eye(3)
BODY_POINT_PX = (288.0, 192.0)


def hovering(velocity=(0.0, 0.0, 0.0)) -> VehicleState:
    return VehicleState(1.0, np.zeros(3), np.asarray(velocity, float), FACING_WALLS.copy(), np.zeros(3))


def observe(offset_px=None, time_s=1.0, odometry=None) -> Observation:
    """Observation with the safe point `offset_px` (right, down) from the body point; None: no target."""
    target = None
    if offset_px is not None:
        safe = (BODY_POINT_PX[0] + offset_px[0], BODY_POINT_PX[1] + offset_px[1])
        target = ServoTarget(safe, BODY_POINT_PX, depth_m=2.0, focal_px=400.0)
    return Observation(time_s, None, odometry or hovering(), target)


def thrust_axis(command: dict) -> np.ndarray:
    return Rotation.from_quat(command["cmd_q"]).as_matrix()[:, 2]


# --------------------------------------------------------------------- PID
def test_pid_terms():
    assert PID(kp=2.0).update(0.5, 0.1) == pytest.approx(1.0)
    integral = PID(kp=0.0, ki=1.0)
    assert integral.update(1.0, 0.5) == pytest.approx(0.5)
    assert integral.update(1.0, 0.5) == pytest.approx(1.0)
    derivative = PID(kp=0.0, kd=1.0)
    assert derivative.update(0.1, 0.1) == 0.0  # no previous error: no derivative kick
    assert derivative.update(0.3, 0.1) == pytest.approx(2.0)


def test_pid_limits_and_reset():
    saturated = PID(kp=10.0, output_limit=1.0)
    assert saturated.update(1.0, 0.1) == 1.0 and saturated.update(-1.0, 0.1) == -1.0
    wound = PID(kp=0.0, ki=1.0, integral_limit=0.2)
    for _ in range(5):
        wound.update(1.0, 1.0)
    assert wound.integral == pytest.approx(0.2)
    gated = PID(kp=0.0, ki=1.0, integrate_below=0.5)
    gated.update(1.0, 1.0)
    assert gated.integral == 0.0  # large errors do not wind the integral up
    gated.update(0.25, 1.0)
    assert gated.integral == pytest.approx(0.25)
    gated.reset()
    assert gated.integral == 0.0 and gated.previous_error is None


def test_pid_refuses_bad_input():
    with pytest.raises(InvalidInputError, match="kd"):
        PID(kp=1.0, kd=math.nan)
    with pytest.raises(InvalidInputError, match="output_limit"):
        PID(kp=1.0, output_limit=0.0)
    pid = PID(kp=1.0)
    with pytest.raises(InvalidInputError, match="dt"):
        pid.update(0.1, 0.0)
    with pytest.raises(InvalidInputError, match="error"):
        pid.update(math.inf, 0.1)


# ------------------------------------------------------- velocity servo
def test_velocity_servo_steers_towards_the_safe_point():
    servo = VisualServoVelocityPID()
    v = servo.update(1.0, observe((20.0, 0.0)), 0.0)["cmd_v"]
    assert v @ RIGHT > 0 and abs(v @ UP) < 1e-12  # safe point to the right: fly right
    servo.reset()
    v = servo.update(1.0, observe((0.0, 20.0)), 0.0)["cmd_v"]
    assert v @ UP < 0 and abs(v @ RIGHT) < 1e-12  # below (image y down): descend


def test_velocity_servo_passes_the_forward_speed_and_limits_the_corrections():
    servo = VisualServoVelocityPID(max_lateral_speed_mps=0.5)
    v = servo.update(1.0, observe((1e4, -1e4)), 2.5)["cmd_v"]
    assert v @ FORWARD == pytest.approx(2.5)
    assert v @ RIGHT == pytest.approx(0.5) and v @ UP == pytest.approx(0.5)
    assert servo.update(1.1, observe((0.0, 0.0)), -1.0)["cmd_v"] @ FORWARD == pytest.approx(-1.0)
    with pytest.raises(InvalidInputError, match="forward_speed_mps"):
        servo.update(1.2, observe((0.0, 0.0)), math.nan)
    with pytest.raises(InvalidInputError, match="max_lateral_speed_mps"):
        VisualServoVelocityPID(max_lateral_speed_mps=0.0)


def test_velocity_servo_hovers_without_a_target():
    servo = VisualServoVelocityPID()
    servo.update(1.0, observe((30.0, 30.0)), 0.0)
    np.testing.assert_array_equal(servo.update(1.1, observe(None), 0.0)["cmd_v"], np.zeros(3))
    assert servo.lateral.integral == 0.0 and servo.vertical.integral == 0.0  # memory dropped


# ------------------------------------------------------- attitude servo
def test_attitude_servo_rolls_and_lifts_towards_the_safe_point():
    mg = BEBOP2_TX2_MASS_KG * GRAVITY_MPS2
    servo = VisualServoAttitudePID(BEBOP2_TX2_MASS_KG)
    right = servo.update(1.0, observe((20.0, 0.0)), 0.0)
    assert thrust_axis(right) @ RIGHT > 0  # rolled right: the thrust pushes right
    servo.reset()
    below = servo.update(1.0, observe((0.0, 20.0)), 0.0)
    assert below["cmd_thrust"] < mg and thrust_axis(below) @ UP == pytest.approx(1.0)
    servo.reset()
    ahead = servo.update(1.0, observe((0.0, 0.0)), 2.0)
    assert thrust_axis(ahead) @ FORWARD > 0  # pitched nose-down for the forward speed


def test_attitude_servo_limits_the_tilt():
    servo = VisualServoAttitudePID(BEBOP2_TX2_MASS_KG, max_tilt_deg=10.0)
    command = servo.update(1.0, observe((1e4, 0.0)), 50.0)
    roll_deg = math.degrees(math.atan2(thrust_axis(command) @ RIGHT, thrust_axis(command) @ UP))
    pitch_deg = math.degrees(math.atan2(thrust_axis(command) @ FORWARD, thrust_axis(command) @ UP))
    assert roll_deg == pytest.approx(10.0, abs=0.5) and pitch_deg == pytest.approx(10.0, abs=0.5)
    with pytest.raises(InvalidInputError, match="mass_kg"):
        VisualServoAttitudePID(0.0)


def test_attitude_servo_hovers_level_without_a_target():
    servo = VisualServoAttitudePID(BEBOP2_TX2_MASS_KG)
    command = servo.update(1.0, observe(None), 0.0)
    rotation = Rotation.from_quat(command["cmd_q"]).as_matrix()
    np.testing.assert_allclose(rotation, FACING_WALLS, atol=1e-12)  # level, heading kept
    assert command["cmd_thrust"] == pytest.approx(BEBOP2_TX2_MASS_KG * GRAVITY_MPS2)


def test_default_servo_for_each_control_abstraction():
    assert isinstance(make_visual_servo("cmd_vel", 0.68, 12.0), VisualServoVelocityPID)
    attitude = make_visual_servo("cmd_ctatt", 0.68, 12.0)
    assert isinstance(attitude, VisualServoAttitudePID) and attitude.max_tilt_rad == pytest.approx(math.radians(12.0))
    with pytest.raises(InvalidInputError, match="control_abstraction"):
        make_visual_servo("cmd_motor_speeds", 0.68, 12.0)
