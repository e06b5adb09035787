"""Frames that do not come: the gap's servo target predicted by odometry; a scan window that starts again."""

from __future__ import annotations

import numpy as np
import pytest

from gapflyt.control.visual_servo import VisualServoVelocityPID
from gapflyt.mission import GapFlytMission, MissionConfig, MissionPhase
from gapflyt.mission.gap_track import PREDICTION_HORIZON_S, GapTrack
from gapflyt.vehicle.airframe import BEBOP2_TX2_BODY
from gapflyt.vehicle.camera_mount import CameraFrame, CameraMount
from gapflyt.vehicle.interface import VehicleInterface
from gapflyt.vehicle.state import VehicleState


def _state(t: float, position) -> VehicleState:
    # Level, facing +y (the mission frame's start heading): body x -> world +y, body y -> world -x.
    rotation = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return VehicleState(t, np.asarray(position, dtype=float), np.zeros(3), rotation, np.zeros(3))


def _track(mount: CameraMount, start: VehicleState, depth_m: float) -> GapTrack:
    pose = mount.pose_of(start)
    heading = np.array([0.0, 1.0, 0.0])
    # The tracker is not used by the prediction.
    return GapTrack(None, mount, wall_point=pose.position + depth_m * pose.rotation[:, 2], wall_normal=heading,
                    reference_rotation=pose.rotation, best_point_px=(0.0, 0.0), lost_frames=6)


def test_predicted_target_follows_the_odometry_and_expires():
    mount = CameraMount()
    start = _state(0.0, [0.0, 0.0, 1.0])
    track = _track(mount, start, 2.5)
    assert track.predicted_target(start) is None  # nothing tracked yet
    camera = mount.camera
    track.note_safe_point((camera.cx + 40.0, camera.cy - 25.0), start)
    same = track.predicted_target(start)
    assert same.safe_point_px == pytest.approx((camera.cx + 40.0, camera.cy - 25.0), abs=1e-6)
    # 0.2 s later the vehicle is 0.1 m to the right (world +x) and 0.5 m closer: the error on the wall shrinks by
    # the 0.1 m moved, and the depth by the 0.5 m; the vertical error stays (within what the up-tilted camera's
    # metres-per-pixel at the body point changes with the depth).
    moved = track.predicted_target(_state(0.2, [0.1, 0.5, 1.0]))
    assert moved.depth_m == pytest.approx(same.depth_m - 0.5, abs=1e-6)
    assert moved.error_m[0] == pytest.approx(same.error_m[0] - 0.1, abs=1e-3)
    assert moved.error_m[1] == pytest.approx(same.error_m[1], abs=5e-3)
    assert track.predicted_target(_state(PREDICTION_HORIZON_S + 0.01, [0.1, 0.5, 1.0])) is None


class _Interface(VehicleInterface):
    """The least a mission needs of its vehicle: velocity commands, a body, a speed-up distance."""

    control_abstraction = "cmd_vel"
    mass_kg = 0.68
    body = BEBOP2_TX2_BODY

    def speed_up_distance_m(self, speed_mps, from_speed_mps=0.0):
        return 0.3 * abs(speed_mps - from_speed_mps)


@pytest.mark.parametrize("missing", [False, True])
def test_a_scan_window_with_a_missing_frame_starts_again(missing):
    """Scan frames are spaced by count: a window with a frame missing would space them unevenly."""
    mount = CameraMount()
    mission = GapFlytMission(MissionConfig(hover_s=0.0, scan_settle_s=0.0), _Interface(), mount,
                             VisualServoVelocityPID())
    mission.update(_state(0.0, [0.0, 0.0, 1.0]))
    assert mission.phase is MissionPhase.SCAN and mission.scans == 1
    blank = np.full((mount.camera.height, mount.camera.width, 3), 128, np.uint8)
    period = 1.0 / mount.frame_rate_hz
    for i in range(mission.scan_window_frames):
        t = (i + (1 if missing and i >= 6 else 0)) * period  # the frame after the sixth is lost
        mission.on_frame(CameraFrame(i, t, blank), _state(t, [0.0, 0.0, 1.0]))
    # A whole window is analysed (a blank one shows no gap: the next scan starts); a broken one is still filling.
    assert mission.scans == (1 if missing else 2)
