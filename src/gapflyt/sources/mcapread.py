"""Messages of an MCAP file as views of the memory-mapped file: no copy of their bytes.

rosbags reads an MCAP chunk into memory and then copies each message out of
it twice; for a bag of raw images that copying is most of the cost of
opening it. This reader walks the same records in place, from the file's
summary (its chunk indexes, channels and schemas), and yields each message's
bytes as a ``memoryview`` of the mapped file. It reads only what it fully
understands: an indexed MCAP whose chunks are not compressed (what ``ros2
bag record`` writes by default, and rosbags' writer); for any other file
:func:`open_mcap` returns None and the caller reads with rosbags.

Messages come in receive-time (``log_time``) order, chunks merged by time
and messages sorted within each chunk, as rosbags orders them.

References
----------
.. [1] MCAP format specification, version 0 (records: Header 0x01, Footer
   0x02, Schema 0x03, Channel 0x04, Message 0x05, Chunk 0x06, Chunk Index
   0x08), https://mcap.dev/spec
"""

from __future__ import annotations

import heapq
import mmap
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from gapflyt.errors import InvalidInputError

__all__ = ["McapChunk", "McapFile", "open_mcap"]

_MAGIC = b"\x89MCAP0\r\n"
_FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK, _CHUNK_INDEX = 0x02, 0x03, 0x04, 0x05, 0x06, 0x08
_FOOTER_BYTES = 1 + 8 + 20  # opcode, length, summary start, summary offset start, crc
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time


class _Malformed(Exception):
    """The file is not an MCAP this reader walks (rosbags reads it instead)."""


@dataclass(frozen=True)
class McapChunk:
    """Where one uncompressed chunk's records lie in the file, and its time span (ns)."""

    start_ns: int
    end_ns: int
    records_offset: int
    records_length: int


def _string(buf, pos: int) -> tuple[str, int]:
    length = _U32.unpack_from(buf, pos)[0]
    end = pos + 4 + length
    if end > len(buf):
        raise _Malformed("string past the end of its record")
    return bytes(buf[pos + 4:end]).decode("utf-8", "replace"), end


def _records(buf, pos: int, end: int) -> Iterator[tuple[int, int, int]]:
    """``(opcode, content offset, content length)`` of the records between `pos` and `end`."""
    while pos < end:
        if pos + 9 > end:
            raise _Malformed("record header past the end")
        opcode, length = buf[pos], _U64.unpack_from(buf, pos + 1)[0]
        content = pos + 9
        if content + length > end:
            raise _Malformed("record past the end")
        yield opcode, content, length
        pos = content + length


class McapFile:
    """An indexed, uncompressed MCAP file, memory-mapped; build it with :func:`open_mcap`.

    Attributes
    ----------
    channels : dict of int to (str, str)
        Channel id to ``(topic, schema name)``; the schema name is the ROS message type.
    chunks : list of McapChunk
        In file order.
    """

    def __init__(self, path: Path):
        self.path = path
        with open(path, "rb") as f:
            self._map = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        buf = self.buf = memoryview(self._map)
        if len(buf) < 2 * len(_MAGIC) + _FOOTER_BYTES or buf[:8] != _MAGIC or buf[-8:] != _MAGIC:
            raise _Malformed("no MCAP magic")
        footer = len(buf) - 8 - _FOOTER_BYTES
        if buf[footer] != _FOOTER:
            raise _Malformed("no footer")
        summary = _U64.unpack_from(buf, footer + 9)[0]
        if summary == 0 or summary > footer:
            raise _Malformed("no summary section")
        schemas: dict[int, str] = {}
        self.channels: dict[int, tuple[str, str]] = {}
        channel_schemas: dict[int, int] = {}
        self.chunks: list[McapChunk] = []
        for opcode, pos, _length in _records(buf, summary, footer):
            if opcode == _SCHEMA:
                schemas[_U16.unpack_from(buf, pos)[0]] = _string(buf, pos + 2)[0]
            elif opcode == _CHANNEL:
                channel, schema = _U16.unpack_from(buf, pos)[0], _U16.unpack_from(buf, pos + 2)[0]
                self.channels[channel] = (_string(buf, pos + 4)[0], "")
                channel_schemas[channel] = schema
            elif opcode == _CHUNK_INDEX:
                self.chunks.append(self._chunk(pos))
        self.channels = {c: (topic, schemas.get(channel_schemas[c], "")) for c, (topic, _) in self.channels.items()}
        if not self.chunks:
            raise _Malformed("no chunk index")

    def _chunk(self, pos: int) -> McapChunk:
        """The chunk a Chunk Index record at `pos` points to; only uncompressed chunks are read."""
        buf = self.buf
        start_ns, end_ns, offset = (_U64.unpack_from(buf, pos + 8 * i)[0] for i in range(3))
        index_bytes = _U32.unpack_from(buf, pos + 32)[0]
        compression, _ = _string(buf, pos + 36 + index_bytes + 8)
        if compression:
            raise _Malformed(f"{compression} chunks")
        if offset + 9 > len(buf) or buf[offset] != _CHUNK:
            raise _Malformed("chunk index points to no chunk")
        # Chunk: start, end, uncompressed size, crc, compression, records length, records.
        head = offset + 9 + 8 + 8 + 8 + 4
        _, head = _string(buf, head)
        records_length = _U64.unpack_from(buf, head)[0]
        if head + 8 + records_length > len(buf):
            raise _Malformed("chunk past the end")
        return McapChunk(start_ns, end_ns, head + 8, records_length)

    def _chunk_messages(self, chunk: McapChunk, channels: set[int], start_ns: int) -> list[tuple[int, int, int, int]]:
        """``(log time, channel, offset, length)`` of the wanted messages of `chunk`, by log time."""
        buf, found = self.buf, []
        for opcode, pos, length in _records(buf, chunk.records_offset, chunk.records_offset + chunk.records_length):
            if opcode != _MESSAGE or length < _MESSAGE_HEAD.size:
                continue
            channel, _seq, log_time, _pub = _MESSAGE_HEAD.unpack_from(buf, pos)
            if channel in channels and log_time >= start_ns:
                found.append((log_time, channel, pos + _MESSAGE_HEAD.size, length - _MESSAGE_HEAD.size))
        found.sort(key=lambda m: m[0])  # stable: equal times keep their order in the chunk
        return found

    def messages(self, channels: set[int], start_ns: int | None = None) -> Iterator[tuple[int, int, memoryview]]:
        """``(channel, log time ns, message bytes)`` of `channels` from `start_ns` on, in log-time order.

        Raises
        ------
        InvalidInputError
            For a chunk whose records run past its end (a damaged file).
        """
        start = 0 if start_ns is None else int(start_ns)
        chunks = sorted((c for c in self.chunks if c.end_ns >= start), key=lambda c: c.start_ns)
        try:
            # Only the record headers are read here (a few per message); the bytes are viewed, not copied.
            listed = [self._chunk_messages(c, channels, start) for c in chunks]
        except (_Malformed, struct.error) as exc:
            raise InvalidInputError(f"{self.path} is corrupt: {exc}") from exc
        for log_time, channel, pos, length in heapq.merge(*listed, key=lambda m: m[0]):
            yield channel, log_time, self.buf[pos:pos + length]


def open_mcap(path) -> McapFile | None:
    """`path` as a :class:`McapFile`, or None where it is not an indexed MCAP with uncompressed chunks."""
    try:
        return McapFile(Path(path))
    except (_Malformed, OSError, ValueError, struct.error):
        return None
