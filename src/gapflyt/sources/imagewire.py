"""``sensor_msgs/Image`` and ``CompressedImage`` fields read straight from their serialised bytes.

A bag's image messages are read without a general deserialiser: their
layout is fixed (a header, a few scalars and strings, then the pixels), so a
short parser gives the stamp, the encoding and the size, and the pixels as a
view of the message's own bytes, not a copy. That is what makes opening a bag
(the stamps of every image) and reading its frames cheap: a general
deserialiser copies every image's pixels, and for ROS 1 converts the whole
message to CDR first.

Both serialisations are read:

ROS 1
    little-endian, packed; ``Header`` is ``seq, sec, nsec, frame_id``;
    strings are a ``uint32`` length and the bytes.
ROS 2 (CDR, XCDR1)
    a 4-byte encapsulation header (``00 00`` big-, ``00 01`` little-endian),
    then each primitive aligned to its size from the end of that header;
    ``Header`` is ``sec (int32), nanosec, frame_id``; strings count and end
    with a NUL.

References
----------
.. [1] ROS 1 serialization, http://wiki.ros.org/msg#Serialization_format
.. [2] OMG DDS-XTypes 1.3, Sec. 7.4.3 (CDR encapsulation and alignment).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from gapflyt.errors import InvalidInputError

__all__ = ["ImageFields", "IMAGE_MSGTYPE", "COMPRESSED_IMAGE_MSGTYPE", "parse_image_message"]

IMAGE_MSGTYPE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE_MSGTYPE = "sensor_msgs/msg/CompressedImage"

#: CDR encapsulation identifiers: CDR_BE, CDR_LE (ROS 2 writes one of these).
_CDR_BIG, _CDR_LITTLE = b"\x00\x00", b"\x00\x01"
_CDR_HEADER_BYTES = 4


@dataclass(frozen=True, eq=False)
class ImageFields:
    """The fields of one image message that reading it needs.

    Attributes
    ----------
    stamp_ns : int
        ``header.stamp``, nanoseconds (0 when the message left it unset).
    encoding : str
        ``Image.encoding``, or ``CompressedImage.format``.
    height, width, step : int
        Pixels, pixels and bytes per row of an ``Image``; 0 for a ``CompressedImage``.
    is_bigendian : bool
        ``Image.is_bigendian``; False for a ``CompressedImage``.
    data : memoryview
        The pixel (or compressed) bytes, a view of the message's bytes.
    """

    stamp_ns: int
    encoding: str
    height: int
    width: int
    step: int
    is_bigendian: bool
    data: memoryview


class _Cursor:
    """Reads primitives from serialised bytes, with CDR's alignment when `cdr`."""

    def __init__(self, raw, cdr: bool, what: str):
        self.buf = memoryview(raw).cast("B")
        self.what = what
        self.cdr = cdr
        if cdr:
            rep = bytes(self.buf[:2])
            if len(self.buf) < _CDR_HEADER_BYTES or rep not in (_CDR_BIG, _CDR_LITTLE):
                raise InvalidInputError(f"{what}: not a CDR message (encapsulation {rep.hex() or 'missing'})")
            self.order = "<" if rep == _CDR_LITTLE else ">"
            self.pos = _CDR_HEADER_BYTES
        else:
            self.order, self.pos = "<", 0

    def _take(self, size: int, align: int) -> int:
        if self.cdr and align > 1:
            offset = self.pos - _CDR_HEADER_BYTES
            self.pos += -offset % align
        start = self.pos
        if size < 0 or start + size > len(self.buf):
            raise InvalidInputError(
                f"{self.what} is truncated: {size} bytes wanted at offset {start} of {len(self.buf)}")
        self.pos = start + size
        return start

    def scalar(self, code: str) -> int:
        size = struct.calcsize(code)
        return struct.unpack_from(self.order + code, self.buf, self._take(size, size))[0]

    def blob(self) -> memoryview:
        length = self.scalar("I")
        start = self._take(length, 1)
        return self.buf[start:start + length]

    def string(self) -> str:
        raw = bytes(self.blob())
        if self.cdr:
            raw = raw[:-1] if raw.endswith(b"\x00") else raw
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise InvalidInputError(f"{self.what} holds a string that is not UTF-8: {exc}") from exc


def parse_image_message(raw, msgtype: str, cdr: bool, what: str = "image message") -> ImageFields:
    """The fields of a serialised ``Image`` or ``CompressedImage``, the pixels not copied.

    Parameters
    ----------
    raw : bytes-like
        The message as stored in the bag.
    msgtype : {"sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"}
    cdr : bool
        True for ROS 2 (CDR), False for ROS 1 serialisation.
    what : str
        Names the message in errors (topic and index).

    Raises
    ------
    InvalidInputError
        For another message type, or bytes too short for the fields they announce.
    """
    if msgtype not in (IMAGE_MSGTYPE, COMPRESSED_IMAGE_MSGTYPE):
        raise InvalidInputError(f"{what}: {msgtype} is not an image message type")
    cur = _Cursor(raw, cdr, what)
    if not cdr:
        cur.scalar("I")  # ROS 1 header.seq
    sec = cur.scalar("i" if cdr else "I")
    nsec = cur.scalar("I")
    cur.string()  # frame_id
    stamp_ns = int(sec) * 1_000_000_000 + int(nsec)
    if msgtype == COMPRESSED_IMAGE_MSGTYPE:
        fmt = cur.string()
        return ImageFields(stamp_ns, fmt, 0, 0, 0, False, cur.blob())
    height, width = cur.scalar("I"), cur.scalar("I")
    encoding = cur.string()
    is_bigendian = bool(cur.scalar("B"))
    step = cur.scalar("I")
    return ImageFields(stamp_ns, encoding, int(height), int(width), int(step), is_bigendian, cur.blob())
