"""A frame that does not come: the gap's servo target predicted by odometry from the last tracked safe point."""

from __future__ import annotations

import numpy as np
import pytest

from gapflyt.mission.gap_track import PREDICTION_HORIZON_S, GapTrack
from gapflyt.vehicle.camera_mount import CameraMount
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

