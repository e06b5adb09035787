"""H.264 over UDP, decoded with PyAV: the Tello's raw stream, and gapflyt's framed stream for MAVLink vehicles.

The Tello sends its H.264 stream in datagrams of up to 1460 bytes with no
container and no framing beyond the NAL start codes; PyAV's parser finds the
packets in the byte stream and the decoder turns them into RGB frames. Each
frame is timed by the arrival of the datagram that completed it (client
monotonic clock). A lost datagram leaves a damaged picture that the decoder
conceals without saying so in the frame, and every later picture until the
next key frame inherits the damage; the decoder's error messages and the
frame's corrupt flag (set when it concealed missing macroblocks, also where a
lost first datagram left no error message) are two signs; a picture lost
whole (or its first datagram, the rest read as the previous picture's tail)
leaves none, and only the next picture's ``frame_num`` shows the gap
(:class:`~gapflyt.links.h264_headers.FrameNumWatch`). :class:`H264Decoder`
watches all three and drops pictures from the first damaged one to the next
sound key frame.

MAVLink carries no video, so the channel beside it is ours
(:func:`frame_datagrams`, :class:`FramedH264Receiver`): each datagram has a
header with the frame's number, its piece and the number of pieces, a key
frame flag and the capture time on the vehicle's clock. The receiver decodes
whole frames only, drops every frame from a loss to the next whole key
frame, and asks the sender for a key frame at once (``KEY_FRAME_REQUEST``,
as RTP's picture loss indication does), so a loss costs a few frames, not a
group of pictures; frames keep their capture time. The sender sends every
datagram ``FRAMED_COPIES`` times, the copies after the whole frame (the
simplest forward error correction: a piece is lost only when every copy
is, 0.04 % of them at 2 % loss, so a 30-datagram key frame arrives whole
99 % of the time instead of 55 %); the receiver keeps the first copy.
"""

from __future__ import annotations

import socket
import struct
import threading
import time
from collections.abc import Callable

import numpy as np

from gapflyt.links.h264_headers import FrameNumWatch

__all__ = ["KEY_FRAME_REQUEST", "FramedH264Receiver", "H264Decoder", "H264UdpReceiver", "frame_datagrams",
           "parse_frame_datagram"]

#: Largest datagram of the stream, bytes.
MAX_VIDEO_DATAGRAM_BYTES = 65_507
#: Datagrams of the framed stream carry at most this many bytes in all (an Ethernet/Wi-Fi MTU less IP/UDP headers).
FRAMED_DATAGRAM_BYTES = 1460
#: Header of a framed datagram: magic, frame number, piece, pieces, flags, capture time (µs, the vehicle's clock).
FRAME_HEADER = struct.Struct(">4sIHHBQ")
FRAME_MAGIC = b"GFV1"
#: Copies of each datagram the framed channel's sender sends (see the module notes).
FRAMED_COPIES = 2
#: Flag of a key frame's datagrams.
KEY_FRAME_FLAG = 1
#: What the receiver sends back to the stream's source to ask for a key frame now.
KEY_FRAME_REQUEST = b"GFV1-KEY"
#: Shortest time between two key frame requests, seconds.
KEY_REQUEST_PERIOD_S = 0.05


def frame_datagrams(data: bytes, frame_number: int, key: bool, capture_s: float,
                    size: int = FRAMED_DATAGRAM_BYTES, copies: int = FRAMED_COPIES) -> list[bytes]:
    """One encoded frame as framed datagrams of at most `size` bytes (header included), in the order to send them.

    Parameters
    ----------
    data : bytes
        The frame's H.264 access unit (Annex B).
    frame_number : int
        Counts the frames sent (wraps at 2**32).
    key : bool
        The frame decodes on its own (IDR).
    capture_s : float
        Capture time on the vehicle's clock (the one its state messages are stamped with), seconds (>= 0).
    copies : int
        Times each datagram is sent (>= 1): the whole frame once, then again.
    """
    chunk = size - FRAME_HEADER.size
    pieces = [data[i:i + chunk] for i in range(0, len(data), chunk)] or [b""]
    stamp = int(round(max(0.0, capture_s) * 1e6))
    once = [FRAME_HEADER.pack(FRAME_MAGIC, frame_number & 0xFFFFFFFF, i, len(pieces), KEY_FRAME_FLAG if key else 0,
                              stamp) + piece for i, piece in enumerate(pieces)]
    return once * max(1, int(copies))


def parse_frame_datagram(datagram: bytes) -> tuple[int, int, int, bool, float, bytes] | None:
    """(frame number, piece, pieces, key, capture time s, payload) of a framed datagram; None if it is not one."""
    if len(datagram) < FRAME_HEADER.size:
        return None
    magic, number, piece, pieces, flags, stamp = FRAME_HEADER.unpack_from(datagram)
    if magic != FRAME_MAGIC or piece >= pieces:
        return None
    return number, piece, pieces, bool(flags & KEY_FRAME_FLAG), stamp / 1e6, datagram[FRAME_HEADER.size:]


class H264Decoder:
    """Turn pieces of an H.264 byte stream into RGB frames, leaving out damaged ones (see the module notes).

    Attributes
    ----------
    damaged : int
        Pictures dropped: decoded with errors, or after an error and before the next key frame.
    """

    def __init__(self):
        import av
        import av.logging

        self._codec = av.CodecContext.create("h264", "r")
        # One thread: its error messages come from the calling thread, where the capture below hears them
        # (a 576x384 picture decodes in a few milliseconds).
        self._codec.thread_count = 1
        # The decoder's error messages are the only sign of a damaged picture: let them through to the capture.
        if av.logging.get_level() is None or av.logging.get_level() > av.logging.ERROR:
            av.logging.set_level(av.logging.ERROR)
        self._capture = av.logging.Capture
        self._frame_nums = FrameNumWatch()
        self._recovering = False
        self.damaged = 0

    def restart(self) -> None:
        """Drop pictures until the next key frame (the caller knows that data was lost)."""
        self._recovering = True

    def feed(self, data: bytes) -> list[np.ndarray]:
        """Decode what `data` completes; returns the sound frames, each uint8 (H, W, 3) RGB."""
        import av

        frames = []
        for packet in self._codec.parse(data):
            if not self._frame_nums.picture_follows(bytes(packet)):
                self._recovering = True  # a picture before this one is missing: this one decodes against the wrong one
            with self._capture() as messages:
                try:
                    decoded = self._codec.decode(packet)
                except av.error.InvalidDataError:
                    decoded = None
            # Error-level messages ("error while decoding MB ...") mean a damaged picture; a picture whose first
            # datagram was lost decodes without one, concealed whole, and only its corrupt flag tells.
            errors = decoded is None or any(level <= av.logging.ERROR for level, _, _ in messages)
            if errors or any(frame.is_corrupt for frame in decoded or ()):
                self._recovering = True
            for frame in decoded or ():
                if frame.key_frame and not errors and not frame.is_corrupt:
                    self._recovering = False
                if self._recovering:
                    self.damaged += 1
                    continue
                frames.append(frame.to_ndarray(format="rgb24"))
        return frames


class _UdpVideoReceiver:
    """A UDP socket bound on `host`:`port` and the thread that reads it until :meth:`close`.

    Subclasses implement ``_datagram(data, source)``; ``on_frame`` is theirs to call.
    """

    #: Name of the reading thread.
    thread_name = "video-receiver"

    def __init__(self, host: str, port: int, on_frame: Callable[[np.ndarray, float], None]):
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._socket.bind((host, port))
        # A short timeout so that close() is noticed promptly.
        self._socket.settimeout(0.1)
        self.port = self._socket.getsockname()[1]
        self._on_frame = on_frame
        self._decoder = H264Decoder()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=self.thread_name, daemon=True)

    def start(self):
        """Start reading; returns the receiver."""
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop the thread and close the socket."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
        self._socket.close()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, source = self._socket.recvfrom(MAX_VIDEO_DATAGRAM_BYTES)
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                return
            self._datagram(data, source)

    def _datagram(self, data: bytes, source) -> None:
        raise NotImplementedError


class H264UdpReceiver(_UdpVideoReceiver):
    """Receive and decode an H.264 stream on one UDP port, in a thread.

    Parameters
    ----------
    host : str
        Local address to bind.
    port : int
        Local port (0: an ephemeral one, see `port`).
    on_frame : callable
        ``on_frame(image, time_s)`` for each decoded frame.
    """

    thread_name = "h264-receiver"

    def _datagram(self, data: bytes, source) -> None:
        arrival = time.monotonic()
        for image in self._decoder.feed(data):
            self._on_frame(image, arrival)


class FramedH264Receiver(_UdpVideoReceiver):
    """Receive gapflyt's framed H.264 stream on one UDP port, in a thread (see the module notes).

    Parameters
    ----------
    host : str
        Local address to bind.
    port : int
        Local port (0: an ephemeral one, see `port`).
    on_frame : callable
        ``on_frame(image, capture_s)`` for each sound frame, `capture_s` on the sender's clock, seconds.

    Attributes
    ----------
    frames_dropped : int
        Frames not delivered: incomplete, or between a loss and the next whole key frame.
    key_requests : int
        Key frames asked for.
    """

    thread_name = "h264-framed-receiver"

    def __init__(self, host: str, port: int, on_frame: Callable[[np.ndarray, float], None]):
        super().__init__(host, port, on_frame)
        self._pending: dict[int, dict] = {}
        self._next: int | None = None
        self._need_key = True
        self._last_request_s = -float("inf")
        self.frames_dropped = self.key_requests = 0

    def _datagram(self, data: bytes, source) -> None:
        parsed = parse_frame_datagram(data)
        if parsed is not None:
            self._add(parsed, source)

    def _add(self, parsed: tuple, source) -> None:
        number, piece, pieces, key, capture_s, payload = parsed
        if self._next is not None and (number - self._next) % 2**32 >= 2**31:
            return  # a piece of a frame already delivered or given up
        frame = self._pending.setdefault(number, {"pieces": {}, "count": pieces, "key": key, "capture_s": capture_s})
        frame["pieces"].setdefault(piece, payload)  # a copy of a piece already here changes nothing
        if len(frame["pieces"]) < frame["count"]:
            return
        del self._pending[number]
        for old in [n for n in self._pending if (number - n) % 2**32 < 2**31]:
            del self._pending[old]  # older frames still incomplete now: lost
        if self._next is not None and number != self._next:
            self.frames_dropped += (number - self._next) % 2**32
            self._need_key = True
        self._next = (number + 1) % 2**32
        if self._need_key and not frame["key"]:
            self.frames_dropped += 1
            self._request_key(source)
            return
        data = b"".join(frame["pieces"][i] for i in range(frame["count"]))
        if frame["key"]:
            self._need_key = False
        for image in self._decoder.feed(data):
            self._on_frame(image, frame["capture_s"])

    def _request_key(self, source) -> None:
        now = time.monotonic()
        if now - self._last_request_s < KEY_REQUEST_PERIOD_S:
            return
        self._last_request_s = now
        self.key_requests += 1
        try:
            self._socket.sendto(KEY_FRAME_REQUEST, source)
        except OSError:
            pass  # the sender is gone; nothing to ask
