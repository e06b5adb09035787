"""Bags that cannot be used: clear InvalidInputErrors, raised before any frame."""

import numpy as np
import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.sources import BagWriter, FrameSelection, open_source, write_bag

from .recordings import recorded_frames


@pytest.mark.slow
def test_no_image_topic_lists_the_topics(tmp_path):
    with BagWriter(tmp_path / "odo.bag") as bag:
        bag.write_odometry("/odom", 0.0, [0, 0, 0], np.eye(3))
        bag.write_twist("/cmd_vel", 0.0, [1, 0, 0])
    with pytest.raises(InvalidInputError, match=r"no image topic.*/cmd_vel \(geometry_msgs/msg/Twist\), "
                                                r"/odom \(nav_msgs/msg/Odometry\)"):
        open_source(tmp_path / "odo.bag")


def test_several_image_topics_need_a_choice(tmp_path, textures):
    with BagWriter(tmp_path / "two.mcap") as bag:
        bag.write_image("/left/image", 0.0, textures[0])
        bag.write_compressed_image("/right/image/compressed", 0.0, textures[1])
    with pytest.raises(InvalidInputError, match="several image topics.*/left/image.*choose one"):
        open_source(tmp_path / "two.mcap")
    (frame,) = open_source(tmp_path / "two.mcap", topic="/right/image/compressed")
    assert frame.name == "/right/image/compressed#0"
    with pytest.raises(InvalidInputError, match="no image topic '/nope'"):
        open_source(tmp_path / "two.mcap", topic="/nope")


@pytest.mark.parametrize("kind", ["bag", "mcap"])
def test_unknown_encoding(tmp_path, textures, kind):
    with BagWriter(tmp_path / f"yuv.{kind}") as bag:
        T = bag._types()
        msg = T["sensor_msgs/msg/Image"](
            header=bag._header(bag._stamp(0.0), "camera"), height=48, width=64, encoding="yuv422",
            is_bigendian=0, step=128, data=np.zeros(48 * 128, np.uint8))
        bag._write("/cam/image", "sensor_msgs/msg/Image", bag._stamp(0.0), msg)
    with pytest.raises(InvalidInputError, match="encoding 'yuv422'.*not supported"):
        open_source(tmp_path / f"yuv.{kind}")


def test_odometry_that_does_not_overlap_the_images(tmp_path, textures):
    with BagWriter(tmp_path / "late.bag") as bag:
        for i in range(3):
            bag.write_image("/cam/image", 0.1 * i, textures[i])
            bag.write_odometry("/odom", 5.0 + 0.1 * i, [0, 0, 0], np.eye(3))
    with pytest.raises(InvalidInputError, match=r"do not overlap the images in time: /odom: 3 messages "
                                                r"from 5.000 s to 5.200 s.*0.000 s to 0.200 s"):
        open_source(tmp_path / "late.bag")


def test_start_past_the_end_of_a_bag(tmp_path, textures):
    path = write_bag(tmp_path / "b.bag", recorded_frames(textures[:3]))
    with pytest.raises(InvalidInputError, match="past the end of the topic /camera/image_raw, which has 3"):
        open_source(path, selection=FrameSelection(start=3))


def test_calibration_of_another_size(tmp_path, textures, calibration):
    from gapflyt.sources import CameraCalibration

    other = CameraCalibration(640, 480, [[500, 0, 320], [0, 500, 240], [0, 0, 1]], [])
    path = write_bag(tmp_path / "b.mcap", recorded_frames(textures[:2]), calibration=calibration)
    with pytest.raises(InvalidInputError, match="is for 640x480 images but the frames of .* are 64x48"):
        open_source(path, calibration=other)


@pytest.mark.parametrize("make, message", [
    (lambda d: d / "missing.bag", "bag not found"),
    (lambda d: (d / "x.bag").write_bytes(b"#ROSBAG V2.0\ngarbage") and d / "x.bag", "cannot read the bag"),
    (lambda d: (d / "bare.mcap").write_bytes(b"\x89MCAP0\r\n") and d / "bare.mcap", "without the metadata.yaml"),
])
def test_unreadable_bags(tmp_path, make, message):
    with pytest.raises(InvalidInputError, match=message):
        open_source(make(tmp_path))


def test_writer_leaves_nothing_half_written(tmp_path, textures):
    target = tmp_path / "out.mcap"
    with pytest.raises(InvalidInputError, match="encoding 'mono8' needs a gray image"):
        with BagWriter(target) as bag:
            bag.write_image("/cam/image", 0.0, textures[0])
            bag.write_image("/cam/image", 0.1, textures[1], encoding="mono8")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(InvalidInputError, match="must end in"):
        BagWriter(tmp_path / "out.zip")
    write_bag(tmp_path / "done.bag", recorded_frames(textures[:1]))
    with pytest.raises(InvalidInputError, match="exists already"):
        BagWriter(tmp_path / "done.bag")


@pytest.mark.parametrize("kind", ["bag", "mcap", "db3"])
def test_truncated_bags_are_refused_by_name(tmp_path, textures, kind):
    """A bag cut short (a recording interrupted, a copy that failed) names the bag, with no traceback."""
    import shutil

    written = write_bag(tmp_path / f"whole.{kind}", recorded_frames(textures))
    storage = written if kind == "bag" else next(written.glob(f"*.{kind}"))
    cut = tmp_path / f"cut.{kind}"
    if kind != "bag":
        shutil.copytree(written, cut)
    target = cut if kind == "bag" else cut / storage.name
    target.write_bytes(storage.read_bytes()[: storage.stat().st_size * 3 // 5])
    with pytest.raises(InvalidInputError, match="cannot read the bag .*cut"):
        list(open_source(cut))
