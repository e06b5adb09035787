"""Image messages read from their bytes agree with rosbags' deserialiser; one-pass bag reads equal two-pass ones."""

import numpy as np
import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.sources import FrameSelection, bagread, open_source, write_bag
from gapflyt.sources.imagemsg import decode_compressed_image, decode_raw_image, encode_compressed_image
from gapflyt.sources.imagewire import COMPRESSED_IMAGE_MSGTYPE, IMAGE_MSGTYPE, parse_image_message

from .recordings import recorded_frames

rosbags_typesys = pytest.importorskip("rosbags.typesys")


def _stores():
    return {"ros1": rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS1_NOETIC),
            "ros2": rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_HUMBLE)}


def _header(store, frame_id, sec=1_700_000_123, nsec=456_789):
    time_type = store.types["builtin_interfaces/msg/Time"]
    header = store.types["std_msgs/msg/Header"]
    extra = {"seq": 42} if any(name == "seq" for name, _ in store.fielddefs["std_msgs/msg/Header"][1]) else {}
    return header(**extra, stamp=time_type(sec=sec, nanosec=nsec), frame_id=frame_id)


def _serialised(store, kind, msg, msgtype, little_endian=True):
    if kind == "ros1":
        return bytes(store.serialize_ros1(msg, msgtype))
    return bytes(store.serialize_cdr(msg, msgtype, little_endian=little_endian))


# Frame ids and encodings of lengths 0-3 mod 4 move every field after them off CDR's 4-byte grid.
@pytest.mark.parametrize("kind, little_endian", [("ros1", True), ("ros2", True), ("ros2", False)])
@pytest.mark.parametrize("frame_id, encoding", [("", "rgb8"), ("cam", "mono16"), ("camera_1", "bgr8"),
                                                 ("c", "bayer_rggb8")])
def test_raw_image_fields_match_rosbags(kind, little_endian, frame_id, encoding):
    store = _stores()[kind]
    data = np.arange(3 * 7 * 5, dtype=np.uint8) * 3
    msg = store.types[IMAGE_MSGTYPE](header=_header(store, frame_id), height=5, width=7, encoding=encoding,
                                     is_bigendian=1, step=21, data=data)
    raw = _serialised(store, kind, msg, IMAGE_MSGTYPE, little_endian)
    fields = parse_image_message(raw, IMAGE_MSGTYPE, cdr=kind == "ros2")
    expected = store.deserialize_ros1(raw, IMAGE_MSGTYPE) if kind == "ros1" else \
        store.deserialize_cdr(raw, IMAGE_MSGTYPE)
    assert fields.stamp_ns == expected.header.stamp.sec * 10**9 + expected.header.stamp.nanosec
    assert (fields.encoding, fields.height, fields.width, fields.step) == (encoding, 5, 7, 21)
    assert fields.is_bigendian
    np.testing.assert_array_equal(np.frombuffer(fields.data, np.uint8), expected.data)


@pytest.mark.parametrize("kind", ["ros1", "ros2"])
@pytest.mark.parametrize("frame_id", ["", "ab", "abc"])
def test_compressed_image_fields_match_rosbags(kind, frame_id, textures):
    store = _stores()[kind]
    jpeg = np.frombuffer(encode_compressed_image(textures[0]), np.uint8)
    msg = store.types[COMPRESSED_IMAGE_MSGTYPE](header=_header(store, frame_id, nsec=7), format="jpeg", data=jpeg)
    raw = _serialised(store, kind, msg, COMPRESSED_IMAGE_MSGTYPE)
    fields = parse_image_message(raw, COMPRESSED_IMAGE_MSGTYPE, cdr=kind == "ros2")
    assert (fields.stamp_ns, fields.encoding) == (1_700_000_123 * 10**9 + 7, "jpeg")
    np.testing.assert_array_equal(decode_compressed_image(fields.encoding, fields.data),
                                  decode_compressed_image("jpeg", jpeg.tobytes()))


@pytest.mark.parametrize("kind", ["ros1", "ros2"])
def test_truncated_or_foreign_messages_are_refused(kind):
    store = _stores()[kind]
    msg = store.types[IMAGE_MSGTYPE](header=_header(store, "cam"), height=2, width=2, encoding="mono8",
                                     is_bigendian=0, step=2, data=np.zeros(4, np.uint8))
    raw = _serialised(store, kind, msg, IMAGE_MSGTYPE)
    with pytest.raises(InvalidInputError, match="truncated"):
        parse_image_message(raw[:-1], IMAGE_MSGTYPE, cdr=kind == "ros2", what="/cam#3")
    with pytest.raises(InvalidInputError, match="not an image message"):
        parse_image_message(raw, "nav_msgs/msg/Odometry", cdr=kind == "ros2")
    if kind == "ros2":
        with pytest.raises(InvalidInputError, match="not a CDR message"):
            parse_image_message(b"\x07\x07" + raw[2:], IMAGE_MSGTYPE, cdr=True)


@pytest.mark.parametrize("encoding, order", [("bgr8", [2, 1, 0]), ("bgra8", [2, 1, 0]), ("rgba8", [0, 1, 2])])
def test_colour_encodings_decode_to_rgb(encoding, order):
    rng = np.random.default_rng(5)
    pixels = rng.integers(0, 256, (6, 5, len(encoding) - 1), dtype=np.uint8)
    step = pixels.shape[1] * pixels.shape[2] + 3  # padded rows
    rows = np.zeros((6, step), np.uint8)
    rows[:, :pixels.shape[1] * pixels.shape[2]] = pixels.reshape(6, -1)
    decoded = decode_raw_image(encoding, 6, 5, step, rows.tobytes())
    np.testing.assert_array_equal(decoded, pixels[..., order])


@pytest.mark.parametrize("kind, compressed", [("bag", None), ("mcap", None), ("mcap", "jpeg"), ("db3", None)])
def test_one_pass_and_two_pass_reads_give_the_same_frames(tmp_path, textures, monkeypatch, kind, compressed):
    path = write_bag(tmp_path / f"clip.{kind}", recorded_frames(textures), compressed=compressed)
    selection = FrameSelection(start=1, step=3)
    scan = bagread.scan_bag(path)
    indices = bagread.plan_bag_frames(scan, selection)
    assert indices == [1, 4, 7] and sorted(scan.raw_images) == indices  # kept from the first pass, no others
    frames_once = list(open_source(path, selection=selection))
    assert bagread.scan_bag(path, keep_bytes=0).raw_images == {}
    monkeypatch.setattr(bagread, "SCAN_KEEP_BYTES", 0)  # what open_source passes on
    frames_twice = list(open_source(path, selection=selection))
    assert [f.index for f in frames_once] == [f.index for f in frames_twice] == indices
    for a, b in zip(frames_once, frames_twice):
        np.testing.assert_array_equal(a.image, b.image)
        assert a.stamp_ns == b.stamp_ns
        np.testing.assert_array_equal(a.odometry.position, b.odometry.position)


def test_a_type_recorded_with_another_definition_is_read_by_that_definition(tmp_path, textures):
    """A bag whose PoseStamped is not the standard one (its MD5 differs) is decoded by the bag's own text."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    standard = get_typestore(Stores.ROS1_NOETIC)
    text, _md5 = standard.generate_msgdef("geometry_msgs/msg/PoseStamped")
    custom_text = text.replace("geometry_msgs/Pose pose", "float64 quality\ngeometry_msgs/Pose pose", 1)
    custom = get_typestore(Stores.EMPTY)
    custom.register(get_types_from_msg(custom_text, "geometry_msgs/msg/PoseStamped"))
    custom_def, custom_md5 = custom.generate_msgdef("geometry_msgs/msg/PoseStamped")
    assert custom_md5 != _md5
    t = custom.types
    path = tmp_path / "custom.bag"
    with Writer(path) as bag:
        images = bag.add_connection("/cam/image", IMAGE_MSGTYPE, typestore=standard)
        poses = bag.add_connection("/pose", "geometry_msgs/msg/PoseStamped", msgdef=custom_def, md5sum=custom_md5)
        for i, img in enumerate(textures[:3]):
            ns = 1_700_000_000 * 10**9 + i * 10**8
            stamp = t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
            header = standard.types["std_msgs/msg/Header"](seq=i, stamp=stamp, frame_id="cam")
            msg = standard.types[IMAGE_MSGTYPE](header=header, height=img.shape[0], width=img.shape[1],
                                                encoding="rgb8", is_bigendian=0, step=img.shape[1] * 3,
                                                data=img.reshape(-1))
            bag.write(images, ns, bytes(standard.serialize_ros1(msg, IMAGE_MSGTYPE)))
            pose = t["geometry_msgs/msg/PoseStamped"](
                header=t["std_msgs/msg/Header"](seq=i, stamp=stamp, frame_id="map"), quality=0.5,
                pose=t["geometry_msgs/msg/Pose"](position=t["geometry_msgs/msg/Point"](x=float(i), y=2.0, z=1.0),
                                                 orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0,
                                                                                              w=1.0)))
            bag.write(poses, ns, bytes(custom.serialize_ros1(pose, "geometry_msgs/msg/PoseStamped")))
    frames = list(open_source(path))
    assert [f.odometry.position.tolist() for f in frames] == [[float(i), 2.0, 1.0] for i in range(3)]
    np.testing.assert_array_equal(frames[2].image, textures[2])


def test_jpeg_components_and_direct_rgb_decoding(textures):
    """Colour JPEGs decode straight to RGB, equal to OpenCV's BGR decoding swapped; gray stays gray."""
    import cv2

    from gapflyt.sources.imagemsg import jpeg_components

    colour = encode_compressed_image(textures[0])
    gray = encode_compressed_image(textures[0][..., 1])
    png = encode_compressed_image(textures[0], "png")
    components = [jpeg_components(np.frombuffer(b, np.uint8)) for b in (colour, gray, png, colour[:3], b"")]
    assert components == [3, 1, None, None, None]
    bgr = cv2.imdecode(np.frombuffer(colour, np.uint8), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(decode_compressed_image("jpeg", colour), bgr[..., ::-1])
    assert decode_compressed_image("jpeg", gray).shape == textures[0].shape[:2]
    with pytest.raises(InvalidInputError, match="cannot decode"):
        decode_compressed_image("jpeg", colour[: len(colour) // 8])
