"""The perception thread's pairing of stamped frames, and the control tick while the mission is busy with a frame."""

from __future__ import annotations

import time

import numpy as np
import pytest

from gapflyt.control.visual_servo import make_visual_servo
from gapflyt.links import FailsafeConfig, StateEstimate, TelloVehicle
from gapflyt.links.messages import yaw_rotation
from gapflyt.mission.config import MissionConfig
from gapflyt.mission.state_machine import GapFlytMission
from gapflyt.mission.status import MissionPhase
from gapflyt.runtime import EstimateHistory, MissionFrame, MissionRuntime, RuntimeConfig
from gapflyt.runtime.loop import _Run
from gapflyt.runtime.perception import FrameFeeder, attitude_uncertainty_rad
from gapflyt.runtime.timing import LoopTiming
from gapflyt.vehicle.camera_mount import CameraMount
from gapflyt.vehicle.state import VehicleState

#: The vehicle's clock runs 100 s behind the local one; the link adds 40 ms (and 5 ms more to every third datagram).
CLOCK_OFFSET_S, LATENCY_S = 100.0, 0.04


def _estimate(vehicle_time_s: float) -> StateEstimate:
    """Flying along +x at 1 m/s from x = 0 at vehicle time 0, heading +x; received over the link."""
    late = 0.005 if round(vehicle_time_s * 100) % 3 == 0 else 0.0
    return StateEstimate(received_s=CLOCK_OFFSET_S + vehicle_time_s + LATENCY_S + late,
                         position=np.array([vehicle_time_s, 0.0, 1.0]), velocity=np.array([1.0, 0.0, 0.0]),
                         rotation=yaw_rotation(0.0), vehicle_time_s=vehicle_time_s)


def _parts():
    vehicle = TelloVehicle(dry_run=True, echo=lambda line: None, failsafe=FailsafeConfig())
    mission = GapFlytMission(MissionConfig(hover_s=0.2), vehicle, CameraMount(),
                             make_visual_servo("cmd_vel", vehicle.mass_kg, 12.0))
    return vehicle, mission


def test_a_stamped_frame_is_paired_with_the_estimate_of_its_capture_whatever_the_latency():
    vehicle, mission = _parts()
    for i in range(60):  # 30 Hz, vehicle time 0 .. 1.97 s
        vehicle.reception.add_estimate(_estimate(i / 30.0))
    frame_m = MissionFrame(_estimate(0.0))
    feeder = FrameFeeder(vehicle, mission, frame_m, EstimateHistory(), 0.033, LoopTiming(), after_frame=lambda: None)
    feeder.pull_estimates()
    # A frame captured at vehicle time 1.2345 s arrives much later (render, encode, link, decode).
    vehicle.reception.add_frame(np.zeros((4, 4, 3), np.uint8), time.monotonic(), stamp_s=1.2345)
    frame = vehicle.reception.frame
    capture_s, uncertainty_s = feeder._capture_time(frame)
    assert uncertainty_s == 0.0  # a stamp is exact
    paired = feeder.history.at(capture_s)
    # Mission frame: the start heading (+x) is +y, so the flight along odometry x is along mission y.
    assert paired.position[1] == pytest.approx(1.2345, abs=1e-3)
    assert paired.position[0] == pytest.approx(0.0, abs=1e-9)
    # Without a stamp the frame is paired by its arrival less the declared delay.
    vehicle.reception.add_frame(np.zeros((4, 4, 3), np.uint8), CLOCK_OFFSET_S + 1.0 + LATENCY_S + 0.033)
    unstamped = vehicle.reception.frame
    capture_s, uncertainty_s = feeder._capture_time(unstamped)
    assert feeder.history.at(capture_s).position[1] == pytest.approx(1.0, abs=6e-3)
    assert uncertainty_s == pytest.approx(feeder.frame_period_s)  # known to about a frame period


@pytest.mark.slow
def test_the_control_tick_hovers_while_a_scan_is_analysed_and_scans_otherwise():
    vehicle, mission = _parts()
    runtime = MissionRuntime(vehicle, mission, RuntimeConfig())
    vehicle.connect()  # dry run: a first-order model answers the commands
    try:
        run = _Run(MissionFrame(vehicle.state()))
        run.feeder = FrameFeeder(vehicle, mission, run.frame, run.history, 0.0, run.timing, after_frame=lambda: None)
        assert runtime._tick(run, time.monotonic()) is None
        time.sleep(0.25)  # past hover_s: the next tick starts the scan
        runtime._tick(run, time.monotonic())
        assert mission.phase is MissionPhase.SCAN
        assert vehicle.sent_commands()[-1][1].speed_mps > 0.1
        # The perception thread holds the mission for longer than 1.5 periods (a scan's analysis): hover.
        with run.feeder.lock:
            run.feeder.busy_since_s = time.monotonic() - 0.2
            runtime._tick(run, time.monotonic())
            assert vehicle.sent_commands()[-1][1].speed_mps == 0.0
            assert run.busy_ticks == 1
        runtime._tick(run, time.monotonic())  # free again: the scan goes on
        assert vehicle.sent_commands()[-1][1].speed_mps > 0.1
    finally:
        vehicle.close()


def test_the_compensated_servo_acts_on_the_error_predicted_to_when_its_command_acts():
    from gapflyt.control.controller_template import Observation, ServoTarget
    from gapflyt.runtime.latency import LatencyCompensatedServo
    from gapflyt.vehicle.state import VehicleState

    # Heading +y (the mission frame's), so right is +x; moving right at 0.5 m/s and up at 0.2 m/s.
    heading_y = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    state = VehicleState(2.0, np.zeros(3), np.array([0.5, 0.0, 0.2]), heading_y, np.zeros(3))
    target = ServoTarget(safe_point_px=(330.0, 180.0), body_point_px=(288.0, 192.0), depth_m=2.0, focal_px=400.0)
    error = target.error_m  # (0.21, -0.06) m: right of and above the body point

    def command(servo, observed):
        servo.reset()
        return servo.update(2.0, Observation(2.0, None, state, observed), 0.0)["cmd_v"]

    compensated = LatencyCompensatedServo(make_visual_servo("cmd_vel", 1.0, 12.0), delay_s=lambda t: 2.1 - t)
    # In 0.1 s the vehicle closes 0.05 m of the rightward error and 0.02 m of the upward one.
    expected_error = error - np.array([0.05, -0.02])
    px = expected_error * 400.0 / 2.0
    predicted = ServoTarget((288.0 + px[0], 192.0 + px[1]), (288.0, 192.0), 2.0, 400.0)
    plain = make_visual_servo("cmd_vel", 1.0, 12.0)
    np.testing.assert_allclose(command(compensated, target), command(plain, predicted), atol=1e-12)
    np.testing.assert_allclose(compensated.last_shift_m, (0.05, -0.02), atol=1e-12)
    assert not np.allclose(command(plain, target), command(plain, predicted))
    # No target: nothing to predict.
    np.testing.assert_allclose(command(compensated, None), command(plain, None))


def test_the_attitude_uncertainty_of_a_frame_is_the_rotation_within_its_time_uncertainty():
    """A pitch-over at 60 deg/s: a frame known to +-33 ms may be 2 deg off; exact times, or a steady attitude, 0."""
    history = EstimateHistory()
    rate = np.radians(60.0)
    for k in range(31):
        t = k / 30.0
        pitch = rate * max(0.0, t - 0.5)  # level until 0.5 s, then pitching
        rotation = np.array([[np.cos(pitch), 0.0, np.sin(pitch)], [0.0, 1.0, 0.0], [-np.sin(pitch), 0.0, np.cos(pitch)]])
        history.add(VehicleState(t, np.zeros(3), np.zeros(3), rotation, np.zeros(3)))
    assert attitude_uncertainty_rad(history, 0.8, 1 / 30) == pytest.approx(rate / 30, rel=0.02)
    assert attitude_uncertainty_rad(history, 0.8, 0.0) == 0.0
    assert attitude_uncertainty_rad(history, 0.2, 1 / 30) == pytest.approx(0.0, abs=1e-7)
    # At the newest estimate the history ends: only the past side counts.
    assert attitude_uncertainty_rad(history, 1.0, 1 / 30) == pytest.approx(rate / 30, rel=0.02)
