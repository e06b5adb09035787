"""open_source: dispatch on the spec, calibration and notes, bad arguments; the reading benchmark."""

import cv2
import numpy as np
import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera
from gapflyt.sources import BagWriter, CameraCalibration, FrameSelection, open_source, write_bag
from gapflyt.sources.bench import bench_reading
from gapflyt.sources.video import write_video

from .recordings import recorded_frames


@pytest.fixture
def folder(tmp_path, textures):
    images = tmp_path / "frames"
    images.mkdir()
    for i, img in enumerate(textures[:3]):
        cv2.imwrite(str(images / f"f{i}.png"), img[..., ::-1])
    return images


@pytest.mark.slow
def test_kinds(tmp_path, folder, textures):
    clip = write_video(tmp_path / "clip.mkv", textures[:3], 10.0)
    bag = write_bag(tmp_path / "b.db3", recorded_frames(textures[:3]))
    assert open_source(folder).source_kind == "images"
    assert open_source(sorted(folder.iterdir())).source_kind == "images"
    assert open_source(str(folder / "f*.png")).source_kind == "images"
    assert open_source([clip]).source_kind == "video"
    assert open_source(bag).source_kind == "ros2"
    assert open_source(bag / "b.db3").source_kind == "ros2"


def test_a_list_cannot_mix_in_videos(tmp_path, folder, textures):
    clip = write_video(tmp_path / "clip.mp4", textures[:3], 10.0)
    with pytest.raises(InvalidInputError, match="one video or one bag at a time"):
        open_source([folder / "f0.png", clip])


def test_calibration_undistorts_file_frames(folder, calibration, textures):
    source = open_source(folder, calibration=calibration, selection=FrameSelection(frames=1))
    (frame,) = list(source)
    assert source.undistorted and source.camera is calibration
    np.testing.assert_array_equal(frame.image, calibration.undistort(textures[0]))
    assert source.pinhole_camera(64, 48) == calibration.camera
    assert not any("ideal pinhole" in note for note in source.notes)


def test_without_calibration_an_ideal_pinhole_is_assumed(folder):
    source = open_source(folder)
    assert source.camera is None and not source.undistorted
    assert source.pinhole_camera(64, 48) == PinholeCamera.from_hfov(64, 48)
    assert any("ideal pinhole" in note for note in source.notes)


def test_uncalibrated_camera_info_is_noted_and_skipped(tmp_path, textures):
    zero = CameraCalibration(64, 48, np.eye(3), [])
    with BagWriter(tmp_path / "z.bag") as bag:
        bag.write_image("/cam/image_raw", 0.0, textures[0])
        bag.write_camera_info("/cam/camera_info", 0.0, zero)
    source = open_source(tmp_path / "z.bag")
    assert source.camera is not None  # eye(3) is a (silly) calibration, not an all-zero one
    with BagWriter(tmp_path / "u.bag") as bag:
        bag.write_image("/cam/image_raw", 0.0, textures[0])
        msg = bag._types()["sensor_msgs/msg/CameraInfo"]
        stamp = bag._stamp(0.0)
        roi = bag._types()["sensor_msgs/msg/RegionOfInterest"](0, 0, 0, 0, False)
        bag._write("/cam/camera_info", "sensor_msgs/msg/CameraInfo", stamp, msg(
            header=bag._header(stamp, "camera"), height=48, width=64, distortion_model="plumb_bob",
            D=np.zeros(5), K=np.zeros(9), R=np.zeros(9), P=np.zeros(12), binning_x=0, binning_y=0, roi=roi))
    source = open_source(tmp_path / "u.bag")
    assert source.camera is None
    assert any("all-zero K" in note for note in source.notes)
    assert any("ideal pinhole" in note for note in source.notes)


@pytest.mark.parametrize("kwargs, message", [
    ({"selection": {"start": 1}}, "selection must be a FrameSelection"),
    ({"calibration": 3}, "calibration must be a file path or a CameraCalibration"),
    ({"max_offset_s": 0.0}, "max_offset_s"),
])
def test_bad_arguments(folder, kwargs, message):
    with pytest.raises(InvalidInputError, match=message):
        open_source(folder, **kwargs)


def test_empty_spec_and_folder_without_metadata(tmp_path):
    with pytest.raises(InvalidInputError, match="no source given"):
        open_source([])
    (tmp_path / "x.mcap").mkdir()
    with pytest.raises(InvalidInputError, match="without metadata.yaml"):
        open_source(tmp_path / "x.mcap")


@pytest.mark.slow
def test_bench_reading_runs(tmp_path):
    rows = bench_reading(frames=4, width=64, height=48, step=1, repeats=1, workdir=tmp_path)
    assert [r["frames_read"] for r in rows] == [3] * 6  # video, three bags, two of them in two passes
    assert all(r["ms_per_frame"] > 0 for r in rows)
