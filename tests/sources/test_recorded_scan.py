"""recorded_scan: reference and scan from recorded frames, derotated by the attitude, posed by the odometry."""

import numpy as np
import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, rotation_about_axis
from gapflyt.geometry.derotation import derotate
from gapflyt.sources import Frame, PoseEstimate
from gapflyt.sources.scan import derotate_frame, frame_attitude, recorded_scan
from gapflyt.vehicle.camera_mount import CameraMount, camera_rotation

#: The camera of the `textures` fixture's 64x48 frames.
CAMERA = PinholeCamera.from_hfov(64, 48)


def _frames(textures, attitude=True, odometry=True, yaw_deg=2.0):
    assert textures[0].shape[:2] == (CAMERA.height, CAMERA.width)
    out = []
    for i, img in enumerate(textures[:4]):
        rot = rotation_about_axis((0, 0, 1), yaw_deg * i)
        odo = PoseEstimate(time_s=0.1 * i, offset_s=0.004 * i, rotation=rot, position=[0.0, 0.03 * i, 1.0])
        att = PoseEstimate(time_s=0.1 * i, offset_s=-0.002, rotation=rot)
        out.append(Frame(index=10 + i, time_s=0.1 * i, image=img, odometry=odo if odometry else None,
                         attitude=att if attitude else None, name=f"f{i}"))
    return out


def test_reference_and_scan_split_at_ref_index(textures):
    frames = _frames(textures, attitude=False, odometry=False)
    scan = recorded_scan(frames, CAMERA, ref_index=2)
    assert scan.reference.index == 12 and [f.index for f in scan.scan] == [10, 11, 13]
    assert not scan.derotated and not scan.has_odometry and scan.largest_offset_s is None
    assert all(np.array_equal(a.image, b.image) for a, b in zip(scan.scan, [frames[0], frames[1], frames[3]]))
    assert any("no recorded attitude" in n for n in scan.notes)
    assert any(n.startswith("no metric size") for n in scan.notes)


def test_scan_is_derotated_to_the_reference_attitude(textures):
    frames = _frames(textures)
    scan = recorded_scan(frames, CAMERA, ref_index=1, uptilt_deg=5.0)
    mount = CameraMount(camera=CAMERA, rotation_body_camera=camera_rotation(5.0))
    ref_rot = mount.pose(np.zeros(3), frames[1].attitude.rotation).rotation
    np.testing.assert_allclose(scan.reference_rotation, ref_rot)
    expected = derotate(frames[3].image, CAMERA, mount.pose(np.zeros(3), frames[3].attitude.rotation).rotation,
                        ref_rot)[0]
    assert scan.derotated and np.array_equal(scan.scan[2].image, expected)
    assert not np.array_equal(scan.scan[2].image, frames[3].image)
    assert np.array_equal(scan.reference.image, frames[1].image)
    # A later frame (tracking) is warped the same way.
    later, done = derotate_frame(frames[3], scan)
    assert done and np.array_equal(later.image, expected)
    assert scan.largest_offset_s == pytest.approx(0.012)


def test_camera_poses_from_the_odometry(textures):
    frames = _frames(textures, attitude=False, yaw_deg=0.0)
    scan = recorded_scan(frames, CAMERA, ref_index=0, uptilt_deg=0.0)
    assert scan.derotated  # the odometry's rotation stands in for the missing IMU
    assert scan.has_odometry and len(scan.scan_poses) == 3
    # Body moves along world y (left): the forward camera sees it as -x (right is camera x).
    moved = scan.reference_pose.rotation.T @ (scan.scan_poses[1].position - scan.reference_pose.position)
    np.testing.assert_allclose(moved, [-0.06, 0.0, 0.0], atol=1e-9)


def test_partial_recordings_are_used_for_neither(textures):
    frames = _frames(textures)
    frames[2] = Frame(index=frames[2].index, time_s=frames[2].time_s, image=frames[2].image, name="f2")
    scan = recorded_scan(frames, CAMERA)
    assert not scan.derotated and not scan.has_odometry
    assert any("no recorded attitude for frames f2" in n for n in scan.notes)
    assert any("no recorded position for frames f2" in n for n in scan.notes)
    assert frame_attitude(frames[2]) is None and derotate_frame(frames[2], scan)[1] is False


def test_bad_scans_are_refused(textures):
    frames = _frames(textures)
    with pytest.raises(InvalidInputError, match="fewer than two images"):
        recorded_scan(frames[:1], CAMERA)
    with pytest.raises(InvalidInputError, match="reference index 4 is past the 4 selected frames"):
        recorded_scan(frames, CAMERA, ref_index=4)
    with pytest.raises(InvalidInputError, match="uptilt_deg"):
        recorded_scan(frames, CAMERA, uptilt_deg=120.0)
    with pytest.raises(InvalidInputError, match="the camera is 32x24 px"):
        recorded_scan(frames, PinholeCamera.from_hfov(32, 24))
    small = Frame(index=99, time_s=None, image=textures[0][:20], name="small")
    with pytest.raises(InvalidInputError, match="frame sizes differ.*small: 20x64"):
        recorded_scan([*frames, small], CAMERA)
