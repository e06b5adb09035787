"""ROS 1 (``.bag``) and ROS 2 (``.db3``, ``.mcap``) bags as a frame source, read with rosbags.

A bag is read in one or two passes. The first (:func:`scan_bag`) reads every
stamp of the image topic and the whole odometry, IMU and ``camera_info``
topics, which are small, so that the selection, the time overlap and the
encodings are checked before the first frame is yielded. Image messages are
not deserialised for it: their stamp and encoding are read from the bytes
before the pixels (:mod:`gapflyt.sources.imagewire`). :func:`read_bag_frames`
then decodes only the selected images: from the messages the first pass kept
when they fit in :data:`SCAN_KEEP_BYTES` (a scan, a clip: one pass), else in a
second pass that stops after the last one. Memory stays bounded by that
budget plus one image and the recorded poses. A ROS 2 bag of one
uncompressed MCAP file is read in place (:mod:`gapflyt.sources.mcapread`),
its messages views of the mapped file; other bags through rosbags' readers.

Times are the messages' header stamps (the bag's receive time where a stamp
is zero); a frame's ``time_s`` counts from the image topic's first stamp.
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gapflyt.errors import InvalidInputError
from gapflyt.sources.calibration import CameraCalibration, calibration_from_camera_info
from gapflyt.sources.frame import Frame
from gapflyt.sources.imagemsg import RAW_ENCODINGS, decode_compressed_image, decode_raw_image
from gapflyt.sources.imagewire import COMPRESSED_IMAGE_MSGTYPE, IMAGE_MSGTYPE, ImageFields, parse_image_message
from gapflyt.sources.mcapread import open_mcap
from gapflyt.sources.posetrack import MAX_MATCH_OFFSET_S, PoseTrack, rotations_from_quaternions
from gapflyt.sources.selection import FrameSelection, select

__all__ = [
    "BAG_SUFFIXES", "IMAGE_TYPES", "POSE_TYPES", "IMU_TYPE", "CAMERA_INFO_TYPE",
    "TopicSummary", "BagInfo", "BagScan", "bag_paths", "is_bag", "bag_info", "scan_bag",
    "plan_bag_frames", "read_bag_frames", "require_rosbags", "open_bag",
]

#: File endings of bags: a ROS 1 file, or the storage file inside a ROS 2 bag folder.
BAG_SUFFIXES = (".bag", ".db3", ".mcap")
IMAGE_TYPES = (IMAGE_MSGTYPE, COMPRESSED_IMAGE_MSGTYPE)
#: Pose topics, preferred first.
POSE_TYPES = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseStamped")
IMU_TYPE = "sensor_msgs/msg/Imu"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"

#: Image messages of up to this many bytes in all are kept from the first
#: pass, so that a short recording or selection (a scan of a few frames,
#: a clip) is read in one pass; longer ones are read again in a second.
SCAN_KEEP_BYTES = 96 * 1024 * 1024


def is_bag(spec) -> bool:
    """Whether `spec` names a bag: a ``.bag``/``.db3``/``.mcap`` path or a folder with ``metadata.yaml``."""
    path = Path(spec)
    return path.suffix.lower() in BAG_SUFFIXES or (path / "metadata.yaml").is_file()


def bag_paths(spec) -> tuple[list[Path], str]:
    """The paths to hand to ``rosbags.highlevel.AnyReader`` and the kind, ``"ros1"`` or ``"ros2"``.

    A ROS 2 bag is a folder holding ``metadata.yaml``; its ``.db3`` or
    ``.mcap`` file may be named instead of the folder.

    Raises
    ------
    InvalidInputError
        If the path does not exist, or is a ROS 2 storage file without its
        ``metadata.yaml`` (rosbags reads ROS 2 bags as folders only).
    """
    path = Path(spec)
    if not path.exists():
        raise InvalidInputError(f"bag not found: {path}")
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise InvalidInputError(f"{path} is a folder without metadata.yaml, so not a ROS 2 bag")
        return [path], "ros2"
    if path.suffix.lower() == ".bag":
        return [path], "ros1"
    if (path.parent / "metadata.yaml").is_file():
        return [path.parent], "ros2"
    raise InvalidInputError(
        f"{path} is a ROS 2 storage file without the metadata.yaml of its bag folder; "
        "pass the bag folder (rosbags reads ROS 2 bags as folders)")


def require_rosbags() -> None:
    """Raise :class:`InvalidInputError` saying how to install rosbags when it is missing."""
    try:
        import rosbags  # noqa: F401
    except ImportError as exc:
        raise InvalidInputError(
            "reading or writing ROS bags needs the rosbags package: pip install 'gapflyt[bags]'") from exc


def _rosbags_typestore(kind: str):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE if kind == "ros2" else Stores.ROS1_NOETIC)


@functools.cache
def _standard_typestore(kind: str):
    """The standard message types of ROS 2 Humble or ROS 1 Noetic, one per process.

    One store per process, so that rosbags compiles each type's deserialiser
    once, not once per bag opened.
    """
    return _rosbags_typestore(kind)


@functools.cache
def _standard_digest(kind: str, msgtype: str) -> str | None:
    """The digest a bag records for the standard `msgtype` (RIHS01 hash, ROS 1 MD5); None if not standard."""
    store = _standard_typestore(kind)
    if msgtype not in store.fielddefs:
        return None
    return store.hash_rihs01(msgtype) if kind == "ros2" else store.generate_msgdef(msgtype)[1]


def _recorded_digest(conn, kind: str) -> str | None:
    digest = getattr(conn, "digest", "") or ""
    if kind == "ros2" and not digest.startswith("RIHS01_"):
        return None  # bags before ROS 2 Iron record no type hash
    return digest or None


def _bag_typestore(conn, kind: str):
    """A typestore holding the definition that `conn`'s bag recorded for its type."""
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

    msgdef = conn.msgdef
    if msgdef.format == MessageDefinitionFormat.MSG:
        types = get_types_from_msg(msgdef.data, conn.msgtype)
    else:
        types = {}
        sep = "=" * 80 + "\n"
        parts = msgdef.data.split(sep)[1:] if msgdef.data.startswith(f"{sep}IDL: ") else [msgdef.data]
        for part in parts:
            types.update(get_types_from_idl(part.split("\n", 1)[1] if part.startswith("IDL: ") else part))
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    return store


class _Bag:
    """An open bag: its topics and connections, its messages, and deserialisation of the small ones.

    Image messages are parsed by :func:`~gapflyt.sources.imagewire.parse_image_message`;
    the others (odometry, IMU, camera_info, strings) by rosbags, with the
    standard types' deserialisers shared by every bag whose recorded type
    digest matches the standard one, and the bag's own definitions otherwise.
    """

    def __init__(self, reader, kind: str, spec, folder: Path | None = None):
        self.reader, self.kind, self.spec = reader, kind, spec
        self._stores: dict[int, object] = {}
        self._mcap = _single_mcap(reader, folder) if kind == "ros2" else None

    @property
    def topics(self):
        return self.reader.topics

    @property
    def connections(self):
        return self.reader.connections

    @property
    def cdr(self) -> bool:
        """Whether messages are CDR (ROS 2) rather than ROS 1 serialised."""
        return self.kind == "ros2"

    @property
    def message_count(self) -> int:
        return self.reader.message_count

    @property
    def start_time(self) -> int:
        """Earliest receive time, ns."""
        return self.reader.start_time

    @property
    def duration(self) -> int:
        """Span of the receive times, ns."""
        return self.reader.duration

    def messages(self, connections=(), start: int | None = None):
        """``(connection, receive time ns, raw bytes)`` in receive-time order; all connections by default.

        A ROS 2 bag of one uncompressed MCAP file is read in place
        (:mod:`gapflyt.sources.mcapread`: the bytes are views of the mapped
        file); any other through rosbags (the bytes are copies).
        """
        if self._mcap is None:
            return self.reader.messages(connections=connections, start=start)
        wanted = list(connections) or list(self.connections)
        by_channel = {}
        for channel, (topic, msgtype) in self._mcap.channels.items():
            conn = next((c for c in wanted if c.topic == topic and c.msgtype == msgtype), None)
            if conn is not None:
                by_channel[channel] = conn
        return ((by_channel[ch], log_time, raw)
                for ch, log_time, raw in self._mcap.messages(set(by_channel), start))

    def deserialize(self, raw, conn):
        """The message `raw` of connection `conn` as rosbags' message object."""
        from rosbags.interfaces import MessageDefinitionFormat
        from rosbags.serde import SerdeError

        store = self._stores.get(id(conn))
        if store is None:
            expected = _standard_digest(self.kind, conn.msgtype)
            recorded = _recorded_digest(conn, self.kind)
            standard = expected is not None and recorded in (None, expected)
            if not standard and conn.msgdef.format == MessageDefinitionFormat.NONE:
                raise InvalidInputError(
                    f"{self.spec}: {conn.topic} has type {conn.msgtype}, which is not a standard type, "
                    "and the bag records no definition of it")
            store = self._stores[id(conn)] = _standard_typestore(self.kind) if standard else \
                _bag_typestore(conn, self.kind)
        try:
            if self.cdr:
                return store.deserialize_cdr(raw, conn.msgtype)
            return store.deserialize_ros1(raw, conn.msgtype)
        except (SerdeError, KeyError, ValueError, IndexError, struct.error) as exc:
            raise InvalidInputError(
                f"{self.spec}: a {conn.msgtype} message on {conn.topic} cannot be decoded: {exc}") from exc


def _single_mcap(reader, folder: Path | None):
    """The bag's storage file as an in-place MCAP reader, when the bag is one uncompressed MCAP file."""
    if folder is None or reader.compression_format or any(folder.glob("*.db3")):
        return None
    files = list(folder.glob("*.mcap"))
    return open_mcap(files[0]) if len(files) == 1 else None


@contextmanager
def open_bag(spec) -> Iterator[_Bag]:
    """The bag `spec` opened with rosbags' reader of its kind; errors as InvalidInputError.

    The reader reads the bag's index (ROS 1) or summary and ``metadata.yaml``
    (ROS 2), not its messages; these are read as they are iterated.
    """
    require_rosbags()
    from rosbags.rosbag1 import Reader as Reader1
    from rosbags.rosbag1 import ReaderError as ReaderError1
    from rosbags.rosbag2 import Reader as Reader2
    from rosbags.rosbag2 import ReaderError as ReaderError2

    errors = (ReaderError1, ReaderError2)
    paths, kind = bag_paths(spec)
    try:
        reader = (Reader2 if kind == "ros2" else Reader1)(paths[0])
        reader.open()
    except (*errors, OSError, ValueError, KeyError) as exc:
        raise InvalidInputError(f"cannot read the bag {spec}: {exc}") from exc
    try:
        yield _Bag(reader, kind, spec, paths[0] if kind == "ros2" else None)
    except errors as exc:
        raise InvalidInputError(f"the bag {spec} is corrupt: {exc}") from exc
    finally:
        reader.close()


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a bag: name, message type, count, and rate from the receive times."""

    name: str
    msgtype: str
    count: int
    first_s: float | None
    last_s: float | None

    @property
    def rate_hz(self) -> float | None:
        """Mean message rate, Hz; None with fewer than two messages or no time span."""
        if self.count < 2 or self.first_s is None or self.last_s <= self.first_s:
            return None
        return (self.count - 1) / (self.last_s - self.first_s)


@dataclass(frozen=True)
class BagInfo:
    """What :func:`bag_info` reports: kind, time span and topics of a bag."""

    path: Path
    kind: str
    start_ns: int
    duration_s: float
    topics: tuple[TopicSummary, ...]

    def table(self) -> list[dict]:
        """One dict per topic (name, type, count, rate_hz), for printing or JSON."""
        return [{"topic": t.name, "type": t.msgtype, "count": t.count, "rate_hz": t.rate_hz}
                for t in self.topics]


def bag_info(path) -> BagInfo:
    """Topics, types, message counts and rates of a ROS 1 or ROS 2 bag.

    Rates come from the receive times of every message (read, not decoded).

    Raises
    ------
    InvalidInputError
        If the bag is missing or unreadable.
    """
    with open_bag(path) as reader:
        kind = reader.kind
        start = int(reader.start_time) if reader.message_count else 0
        spans: dict[str, list[int]] = {}
        for conn, logtime, _raw in reader.messages():
            span = spans.setdefault(conn.topic, [logtime, logtime])
            span[0], span[1] = min(span[0], logtime), max(span[1], logtime)
        topics = tuple(
            TopicSummary(
                name=name, msgtype=info.msgtype or "(several types)", count=int(info.msgcount),
                first_s=(spans[name][0] - start) / 1e9 if name in spans else None,
                last_s=(spans[name][1] - start) / 1e9 if name in spans else None,
            )
            for name, info in sorted(reader.topics.items())
        )
        duration = reader.duration / 1e9 if reader.message_count else 0.0
    return BagInfo(path=Path(path), kind=kind, start_ns=start, duration_s=duration, topics=topics)


def _topic_list(reader) -> str:
    return ", ".join(f"{name} ({info.msgtype})" for name, info in sorted(reader.topics.items())) or "none"


def _pick_topic(reader, types, wanted: str | None, what: str, required: bool) -> str | None:
    """The topic of one of `types` to read: `wanted`, the only one, or an error listing the choice."""
    topics = reader.topics
    if wanted is not None:
        if wanted not in topics or topics[wanted].msgtype not in types:
            raise InvalidInputError(
                f"the bag has no {what} topic {wanted!r}; its topics: {_topic_list(reader)}")
        return wanted
    matching = sorted((types.index(info.msgtype), name) for name, info in topics.items()
                      if info.msgtype in types)
    if not matching:
        if required:
            raise InvalidInputError(
                f"the bag has no {what} topic ({', '.join(types)}); its topics: {_topic_list(reader)}")
        return None
    if required and len(matching) > 1:
        names = ", ".join(name for _, name in matching)
        raise InvalidInputError(f"the bag has several {what} topics ({names}); choose one with topic=")
    return matching[0][1]


def _stamp_ns(msg, logtime: int) -> int:
    stamp = msg.header.stamp
    ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return ns if ns else int(logtime)


def _vec(v) -> list[float]:
    return [v.x, v.y, v.z]


def _quat(q) -> list[float]:
    return [q.x, q.y, q.z, q.w]


class _PoseCollector:
    """Accumulates the messages of a pose topic (Odometry, PoseStamped or Imu) into a PoseTrack."""

    def __init__(self, topic: str, msgtype: str):
        self.topic, self.msgtype = topic, msgtype
        self.stamps, self.quats, self.positions, self.velocities, self.rates = [], [], [], [], []
        self.has_orientation = True

    def add(self, msg, logtime: int) -> None:
        self.stamps.append(_stamp_ns(msg, logtime))
        if self.msgtype == IMU_TYPE:
            # REP 145: covariance[0] == -1 means the IMU gives no orientation.
            self.has_orientation &= float(msg.orientation_covariance[0]) != -1.0
            self.quats.append(_quat(msg.orientation))
            self.rates.append(_vec(msg.angular_velocity))
            return
        pose = msg.pose.pose if self.msgtype == POSE_TYPES[0] else msg.pose
        self.quats.append(_quat(pose.orientation))
        self.positions.append(_vec(pose.position))
        if self.msgtype == POSE_TYPES[0]:
            self.velocities.append(_vec(msg.twist.twist.linear))
            self.rates.append(_vec(msg.twist.twist.angular))

    def track(self) -> PoseTrack | None:
        if not self.stamps or not self.has_orientation:
            return None
        rot = rotations_from_quaternions(np.array(self.quats), self.topic)
        vel = None
        if self.velocities:
            # Odometry's twist is in the child (body) frame; VehicleState wants the world frame.
            vel = np.einsum("nij,nj->ni", rot, np.array(self.velocities))
        return PoseTrack(
            topic=self.topic, stamps_ns=np.array(self.stamps, dtype=np.int64), rotations=rot,
            positions=np.array(self.positions) if self.positions else None, velocities=vel,
            body_rates=np.array(self.rates) if self.rates else None,
        )


@dataclass(frozen=True, eq=False)
class BagScan:
    """The first pass over a bag: image stamps and the recorded poses and calibration.

    Attributes
    ----------
    spec : str
        The bag as given.
    kind : {"ros1", "ros2"}
    image_topic, image_type : str
    stamps_ns : ndarray of int64, shape (N,)
        Stamp of every image message, in bag order.
    logtimes_ns : ndarray of int64, shape (N,)
        Receive time of every image message, to restart the second pass there.
    odometry, attitude : PoseTrack or None
    calibration : CameraCalibration or None
        From the first usable ``camera_info`` message.
    image_shape : (int, int) or None
        ``(height, width)`` of the first raw image; None for compressed images.
    notes : list of str
        What was chosen or left out, in words.
    raw_images : dict of int to bytes
        The serialised image messages by index, kept from this pass when
        they fit in :data:`SCAN_KEEP_BYTES`, so that reading the selected
        frames decodes them without a second pass (empty otherwise).
        :func:`plan_bag_frames` drops the ones its selection leaves out.
    """

    spec: str
    kind: str
    image_topic: str
    image_type: str
    stamps_ns: np.ndarray
    logtimes_ns: np.ndarray
    odometry: PoseTrack | None
    attitude: PoseTrack | None
    calibration: CameraCalibration | None
    image_shape: tuple[int, int] | None = None
    notes: list[str] = field(default_factory=list)
    raw_images: dict[int, bytes] = field(default_factory=dict, repr=False)

    @property
    def origin_ns(self) -> int:
        """Stamp that frame times count from: the image topic's first stamp."""
        return int(self.stamps_ns.min())


def _camera_info_topic(reader, image_topic: str) -> str | None:
    """The camera_info beside the image topic (same namespace) if there is one, else the first."""
    infos = sorted(name for name, info in reader.topics.items() if info.msgtype == CAMERA_INFO_TYPE)
    namespace = image_topic.rsplit("/", 1)[0]
    beside = [name for name in infos if name.rsplit("/", 1)[0] == namespace]
    return (beside or infos or [None])[0]


def _check_encoding(fields: ImageFields, msgtype: str, topic: str) -> None:
    if msgtype == IMAGE_TYPES[0] and fields.encoding not in RAW_ENCODINGS:
        raise InvalidInputError(
            f"{topic} has image encoding {fields.encoding!r}, which is not supported; "
            f"supported: {', '.join(RAW_ENCODINGS)}")
    if msgtype == IMAGE_TYPES[1] and "compresseddepth" in fields.encoding.lower():
        raise InvalidInputError(f"{topic} holds compressed depth images ({fields.encoding!r}), not supported")


def scan_bag(spec, topic: str | None = None, odometry_topic: str | None = None,
             imu_topic: str | None = None, keep_bytes: int | None = None) -> BagScan:
    """First pass over a bag: pick the topics, read image stamps, poses and camera_info.

    Parameters
    ----------
    spec : str or Path
        ``.bag`` file, ROS 2 bag folder, or its ``.db3``/``.mcap`` file.
    topic : str, optional
        Image topic; needed when the bag has several.
    odometry_topic, imu_topic : str, optional
        Default: the first ``nav_msgs/Odometry`` topic (else ``PoseStamped``),
        and the first ``sensor_msgs/Imu`` topic, in name order.
    keep_bytes : int, optional
        Keep the image messages read when they total at most this many bytes
        (:attr:`BagScan.raw_images`); 0 keeps none. Default: :data:`SCAN_KEEP_BYTES`.

    Raises
    ------
    InvalidInputError
        No image topic (the message lists the bag's topics), an ambiguous or
        unknown topic, an unsupported image encoding, an empty image topic.
    """
    with open_bag(spec) as reader:
        kind = reader.kind
        image_topic = _pick_topic(reader, IMAGE_TYPES, topic, "image", required=True)
        pose_topic = _pick_topic(reader, POSE_TYPES, odometry_topic, "odometry", required=False)
        imu = _pick_topic(reader, (IMU_TYPE,), imu_topic, "IMU", required=False)
        info_topic = _camera_info_topic(reader, image_topic)
        wanted = {t for t in (image_topic, pose_topic, imu, info_topic) if t}
        conns = [c for c in reader.connections if c.topic in wanted]
        image_type = reader.topics[image_topic].msgtype
        collectors = {t: _PoseCollector(t, reader.topics[t].msgtype) for t in (pose_topic, imu) if t}
        stamps, logtimes, info_msgs, shape = [], [], [], None
        raw_images, kept_bytes = {}, 0
        keep_bytes = SCAN_KEEP_BYTES if keep_bytes is None else keep_bytes
        for conn, logtime, raw in reader.messages(connections=conns):
            if conn.topic == image_topic:
                if raw_images is not None:
                    # Keeping the bytes read anyway costs no copy; past the budget, a second pass reads them.
                    kept_bytes += len(raw)
                    if kept_bytes > keep_bytes:
                        raw_images = None
                    else:
                        raw_images[len(stamps)] = raw
                # Only the fields before the pixels are read: no copy of the image.
                fields = parse_image_message(raw, image_type, reader.cdr, f"{image_topic}#{len(stamps)}")
                _check_encoding(fields, image_type, image_topic)
                if shape is None and image_type == IMAGE_TYPES[0]:
                    shape = (fields.height, fields.width)
                stamps.append(fields.stamp_ns or int(logtime))
                logtimes.append(int(logtime))
            elif conn.topic == info_topic:
                if not info_msgs:
                    info_msgs.append(reader.deserialize(raw, conn))
            else:
                collectors[conn.topic].add(reader.deserialize(raw, conn), logtime)
    if not stamps:
        raise InvalidInputError(f"the image topic {image_topic} of {spec} holds no message")
    notes = [f"images from {image_topic} ({image_type.rsplit('/', 1)[-1]}, {len(stamps)} messages)"]
    tracks = {t: c.track() for t, c in collectors.items()}
    for t, c in collectors.items():
        if tracks[t] is None:
            notes.append(f"{t} gives no orientation; it is not used")
    calibration = _bag_calibration(info_msgs, info_topic, notes)
    return BagScan(
        spec=str(spec), kind=kind, image_topic=image_topic, image_type=image_type,
        stamps_ns=np.array(stamps, dtype=np.int64), logtimes_ns=np.array(logtimes, dtype=np.int64),
        odometry=tracks.get(pose_topic), attitude=tracks.get(imu), calibration=calibration,
        image_shape=shape, notes=notes, raw_images=raw_images or {},
    )


def _bag_calibration(info_msgs, info_topic, notes) -> CameraCalibration | None:
    if not info_msgs:
        return None
    try:
        return calibration_from_camera_info(info_msgs[0], source=f"{info_topic} in the bag")
    except InvalidInputError as exc:
        notes.append(f"{exc}; it is not used")
        return None


def plan_bag_frames(scan: BagScan, selection: FrameSelection,
                    max_offset_s: float = MAX_MATCH_OFFSET_S) -> list[int]:
    """Indices of the image messages that `selection` keeps, checked against the recorded poses.

    Raises
    ------
    InvalidInputError
        Selection past the end, or odometry / IMU that does not overlap the
        selected images in time.
    """
    origin = scan.origin_ns
    times = (scan.stamps_ns - origin) / 1e9
    candidates = ((i, float(times[i]), i) for i in range(times.size))
    indices = list(select(selection, candidates, f"the topic {scan.image_topic}"))
    for track in (scan.odometry, scan.attitude):
        if track is not None:
            track.check_overlap(scan.stamps_ns[indices], origin, max_offset_s)
    for index in set(scan.raw_images) - set(indices):
        del scan.raw_images[index]
    return indices


def _decode_image(fields: ImageFields, msgtype: str) -> np.ndarray:
    if msgtype == IMAGE_TYPES[1]:
        return decode_compressed_image(fields.encoding, fields.data)
    return decode_raw_image(fields.encoding, fields.height, fields.width, fields.step, fields.data,
                            fields.is_bigendian)


def _selected_messages(scan: BagScan, indices: list[int]) -> Iterator[tuple[int, bytes]]:
    """``(index, serialised message)`` of the image messages at `indices`, kept by the scan or read again."""
    if all(i in scan.raw_images for i in indices):
        yield from ((i, scan.raw_images[i]) for i in indices)
        return
    wanted = set(indices)
    first, last = indices[0], indices[-1]
    with open_bag(scan.spec) as reader:
        conns = [c for c in reader.connections if c.topic == scan.image_topic]
        # The reader yields messages in receive-time order, as in the first pass, so
        # restart at the first selected one; equal receive times are counted from the first.
        start = int(scan.logtimes_ns[first])
        index = int(np.searchsorted(scan.logtimes_ns, start, side="left")) - 1
        for _conn, _logtime, raw in reader.messages(connections=conns, start=start):
            index += 1
            if index in wanted:
                yield index, raw
            if index >= last:
                return


def read_bag_frames(scan: BagScan, indices: list[int],
                    max_offset_s: float = MAX_MATCH_OFFSET_S) -> Iterator[Frame]:
    """Decode the image messages at `indices` (increasing) into frames.

    The messages come from the first pass where it kept them
    (:attr:`BagScan.raw_images`), else from a second pass that starts at the
    first selected message and stops after the last. Each frame carries the
    odometry and IMU attitude nearest in time (None when more than
    `max_offset_s` away), with the offset.
    """
    if not indices:
        return
    origin = scan.origin_ns
    cdr = scan.kind == "ros2"
    for index, raw in _selected_messages(scan, indices):
        fields = parse_image_message(raw, scan.image_type, cdr, f"{scan.image_topic}#{index}")
        stamp = int(scan.stamps_ns[index])
        yield Frame(
            index=index, time_s=(stamp - origin) / 1e9, image=_decode_image(fields, scan.image_type),
            odometry=None if scan.odometry is None else scan.odometry.nearest(stamp, origin, max_offset_s),
            attitude=None if scan.attitude is None else scan.attitude.nearest(stamp, origin, max_offset_s),
            stamp_ns=stamp, name=f"{scan.image_topic}#{index}",
        )
