"""ROS 1 and ROS 2 bags written with rosbags' writers and read back through every path."""

import numpy as np
import pytest

from gapflyt.sources import BagWriter, FrameSelection, bag_info, open_source, write_bag
from gapflyt.sources.imagemsg import decode_raw_image, encode_raw_image, mosaic_bayer

from .recordings import recorded_frames

KINDS = ["bag", "mcap", "db3"]


@pytest.fixture(scope="module")
def bags(tmp_path_factory, textures, calibration):
    folder = tmp_path_factory.mktemp("bags")
    frames = recorded_frames(textures)
    twists = [(0.1 * i, (1.0, 0.0, 0.0), (0.0, 0.0, 0.2)) for i in range(5)]
    return {kind: write_bag(folder / f"flight.{kind}", frames, calibration=calibration, twists=twists)
            for kind in KINDS}


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_bag_info(bags, kind):
    info = bag_info(bags[kind])
    assert info.kind == ("ros1" if kind == "bag" else "ros2")
    rows = {row["topic"]: row for row in info.table()}
    assert rows["/camera/image_raw"]["type"] == "sensor_msgs/msg/Image"
    assert {t: r["count"] for t, r in rows.items()} == {
        "/camera/image_raw": 10, "/camera/camera_info": 10, "/odom": 10, "/imu": 10, "/cmd_vel": 5}
    assert rows["/odom"]["rate_hz"] == pytest.approx(10.0)
    assert info.duration_s == pytest.approx(0.91)


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_frames_poses_and_camera_info(bags, textures, calibration, kind):
    source = open_source(bags[kind], selection=FrameSelection(start=2, frames=3, step=3), undistort=False)
    assert source.source_kind == ("ros1" if kind == "bag" else "ros2")
    np.testing.assert_allclose(source.camera.K, calibration.K)
    np.testing.assert_allclose(source.camera.distortion, calibration.distortion)
    frames = list(source)
    assert [f.index for f in frames] == [2, 5, 8]
    expected = recorded_frames(textures)
    for frame in frames:
        truth = expected[frame.index]
        assert frame.time_s == pytest.approx(truth.time_s, abs=1e-9)
        np.testing.assert_array_equal(frame.image, truth.image)
        odo = frame.odometry
        assert odo.offset_s == pytest.approx(0.01, abs=1e-9) and odo.topic == "/odom"
        np.testing.assert_allclose(odo.position, truth.odometry.position, atol=1e-12)
        np.testing.assert_allclose(odo.rotation, truth.odometry.rotation, atol=1e-9)
        np.testing.assert_allclose(odo.velocity, truth.odometry.velocity, atol=1e-9)  # back in the world frame
        np.testing.assert_allclose(odo.body_rates, [0.0, 0.0, 0.9])
        assert frame.attitude.offset_s == 0.0
        np.testing.assert_allclose(frame.attitude.rotation, truth.attitude.rotation, atol=1e-9)
        state = odo.as_vehicle_state()
        assert state.is_finite() and state.time_s == pytest.approx(truth.time_s + 0.01)


@pytest.mark.slow
def test_storage_file_and_folder_name_the_same_bag(bags):
    folder = bags["mcap"]
    assert folder.is_dir() and (folder / "metadata.yaml").is_file()
    by_file = [f.index for f in open_source(folder / "flight.mcap", selection=FrameSelection(frames=2))]
    assert by_file == [0, 1]


@pytest.mark.slow
def test_start_time_and_undistortion_from_camera_info(bags, calibration):
    source = open_source(bags["bag"], selection=FrameSelection(start_time_s=0.35, frames=1))
    (frame,) = list(source)
    assert frame.index == 4 and source.undistorted
    raw = next(iter(open_source(bags["bag"], selection=FrameSelection(start=4, frames=1), undistort=False)))
    np.testing.assert_array_equal(frame.image, calibration.undistort(raw.image))
    assert any("camera_info" in note and "undistorted" in note for note in source.notes)


ENCODINGS = ["rgb8", "bgr8", "mono8", "mono16", "16UC1",
             "bayer_rggb8", "bayer_bggr8", "bayer_gbrg8", "bayer_grbg8"]


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["bag", "mcap"])
@pytest.mark.parametrize("encoding", ENCODINGS)
def test_raw_encodings(tmp_path, textures, kind, encoding):
    gray = encoding.startswith(("mono", "16"))
    image = textures[0].mean(axis=2).astype(np.uint8) if gray else textures[0]
    with BagWriter(tmp_path / f"enc.{kind}") as bag:
        bag.write_image("/cam/image", 0.0, image, encoding=encoding)
        bag.write_image("/cam/image", 0.1, image, encoding=encoding)
    frames = list(open_source(tmp_path / f"enc.{kind}"))
    assert len(frames) == 2
    out = frames[1].image
    if encoding.startswith("bayer"):
        # Demosaicking is exact only where colour is smooth: compare away from the border.
        assert out.shape == image.shape
        assert np.abs(out[4:-4, 4:-4].astype(int) - image[4:-4, 4:-4]).mean() < 6.0
    else:
        np.testing.assert_array_equal(out, image)


def test_bayer_pattern_names_match_ros(textures):
    flat = np.zeros((16, 16, 3), np.uint8)
    flat[...] = (200, 100, 30)
    for encoding in ENCODINGS[5:]:
        _h, _w, step, data = encode_raw_image(flat, encoding)
        assert mosaic_bayer(flat, encoding)[0, 0] == {"r": 200, "g": 100, "b": 30}[encoding[6]]
        out = decode_raw_image(encoding, 16, 16, step, data)
        np.testing.assert_allclose(out[4:12, 4:12], flat[4:12, 4:12], atol=2)


def test_big_endian_and_padded_rows():
    values = np.array([[0, 257 * 100], [65535, 257 * 7]], dtype=">u2")
    out = decode_raw_image("mono16", 2, 2, 4, values.tobytes(), is_bigendian=True)
    np.testing.assert_array_equal(out, [[0, 100], [255, 7]])
    padded = np.zeros((2, 8), np.uint8)
    padded[:, :6] = [[1, 2, 3, 4, 5, 6], [7, 8, 9, 10, 11, 12]]
    out = decode_raw_image("rgb8", 2, 2, 8, padded.tobytes())
    np.testing.assert_array_equal(out[1, 1], [10, 11, 12])


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["jpeg", "png"])
def test_compressed_images(tmp_path, textures, fmt):
    frames = recorded_frames(textures[:4])
    path = write_bag(tmp_path / "c.mcap", frames, compressed=fmt)
    assert bag_info(path).table()[0]["type"] == "sensor_msgs/msg/CompressedImage"
    out = list(open_source(path, selection=FrameSelection(step=2)))
    assert [f.index for f in out] == [0, 2]
    error = np.abs(out[1].image.astype(int) - textures[2]).mean()
    assert error == 0 if fmt == "png" else error < 3.0


def test_pose_stamped_and_imu_without_orientation(tmp_path, textures):
    with BagWriter(tmp_path / "p.bag") as bag:
        for i in range(4):
            bag.write_image("/cam/image", 0.1 * i, textures[i])
            bag.write_pose("/pose", 0.1 * i + 0.03, [i, 0, 0], np.eye(3))
        bag._write("/imu", "sensor_msgs/msg/Imu", bag._stamp(0.0), _imu_without_orientation(bag))
    source = open_source(tmp_path / "p.bag")
    frames = list(source)
    assert frames[2].odometry.offset_s == pytest.approx(0.03)
    assert frames[2].odometry.velocity is None and frames[2].attitude is None
    assert not frames[2].odometry.as_vehicle_state().is_finite()
    assert any("/imu gives no orientation" in note for note in source.notes)


def _imu_without_orientation(bag):
    T = bag._types()
    zero3 = T["geometry_msgs/msg/Vector3"](0.0, 0.0, 0.0)
    return T["sensor_msgs/msg/Imu"](
        header=bag._header(bag._stamp(0.0), "imu"), orientation=T["geometry_msgs/msg/Quaternion"](0, 0, 0, 1),
        orientation_covariance=np.array([-1.0] + [0.0] * 8), angular_velocity=zero3,
        angular_velocity_covariance=np.zeros(9), linear_acceleration=zero3,
        linear_acceleration_covariance=np.zeros(9))


def test_frames_far_from_any_pose_get_none(tmp_path, textures):
    with BagWriter(tmp_path / "gap.mcap") as bag:
        for i in range(6):
            bag.write_image("/cam/image", 0.5 * i, textures[i])
        bag.write_odometry("/odom", 0.0, [0, 0, 0], np.eye(3))
    frames = list(open_source(tmp_path / "gap.mcap"))
    assert frames[0].odometry is not None and frames[1].odometry is None
