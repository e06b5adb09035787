"""The in-place MCAP reader gives rosbags' messages, in rosbags' order; other files go to rosbags."""

import shutil

import numpy as np
import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.sources import BagWriter, open_source, write_bag
from gapflyt.sources.bagread import open_bag
from gapflyt.sources.mcapread import open_mcap

from .recordings import recorded_frames

pytest.importorskip("rosbags")


@pytest.fixture()
def flight(tmp_path, textures, calibration):
    """An MCAP bag with images, camera_info, odometry, IMU and twists, interleaved in time."""
    twists = [(0.05 + 0.1 * i, (1.0, 0.0, 0.0), (0.0, 0.0, 0.2)) for i in range(5)]
    return write_bag(tmp_path / "flight.mcap", recorded_frames(textures), calibration=calibration, twists=twists)


def _listed(messages):
    return [(conn.topic, time_ns, bytes(raw)) for conn, time_ns, raw in messages]


def test_messages_equal_rosbags_in_order(flight):
    with open_bag(flight) as bag:
        assert bag._mcap is not None  # this bag is read in place
        assert _listed(bag.messages()) == _listed(bag.reader.messages())
        images = [c for c in bag.connections if c.topic == "/camera/image_raw"]
        times = [t for _c, t, _raw in bag.reader.messages(connections=images)]
        start = times[4]
        assert _listed(bag.messages(images, start=start)) == _listed(bag.reader.messages(connections=images,
                                                                                          start=start))
        assert len(_listed(bag.messages(images, start=start))) == len(times) - 4


def test_frames_read_in_place_equal_frames_read_by_rosbags(flight, textures, monkeypatch):
    in_place = list(open_source(flight, undistort=False))
    monkeypatch.setattr("gapflyt.sources.bagread.open_mcap", lambda path: None)
    copied = list(open_source(flight, undistort=False))
    assert len(in_place) == len(copied) == len(textures)
    for a, b in zip(in_place, copied):
        np.testing.assert_array_equal(a.image, b.image)
        assert a.stamp_ns == b.stamp_ns and a.odometry.offset_s == b.odometry.offset_s


def test_files_it_does_not_walk_are_left_to_rosbags(tmp_path, flight):
    storage = next(flight.glob("*.mcap"))
    data = storage.read_bytes()
    for name, content in (("empty", b""), ("magic only", data[:8]), ("no footer", data[:-40] + data[-8:])):
        (tmp_path / "x.mcap").write_bytes(content)
        assert open_mcap(tmp_path / "x.mcap") is None, name
    # A second storage file in the folder: rosbags reads the bag.
    shutil.copy(storage, flight / "other.mcap")
    with open_bag(flight) as bag:
        assert bag._mcap is None


def test_a_damaged_chunk_is_named(tmp_path, textures):
    with BagWriter(tmp_path / "d.mcap") as bag:
        for i in range(3):
            bag.write_image("/cam/image", 0.1 * i, textures[i])
    storage = next((tmp_path / "d.mcap").glob("*.mcap"))
    data = bytearray(storage.read_bytes())
    # The first message record's length (after the chunk's fixed fields) made to run past the chunk.
    mcap = open_mcap(storage)
    first_record = mcap.chunks[0].records_offset
    data[first_record + 1:first_record + 9] = (2**40).to_bytes(8, "little")
    storage.write_bytes(bytes(data))
    assert open_mcap(storage) is not None  # the summary is intact: the damage is found in the chunk
    with pytest.raises(InvalidInputError, match=r"d\.mcap is corrupt: record past the end"):
        list(open_source(tmp_path / "d.mcap"))
