"""An H.264 elementary stream over UDP, decoded with PyAV: the Tello's video (port 11111).

The Tello sends its H.264 stream in datagrams of up to 1460 bytes with no
container and no framing beyond the NAL start codes; PyAV's parser finds the
packets in the byte stream and the decoder turns them into RGB frames. Each
frame is timed by the arrival of the datagram that completed it (client
monotonic clock).
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable

import numpy as np

__all__ = ["H264Decoder", "H264UdpReceiver"]

#: Largest datagram of the stream, bytes.
MAX_VIDEO_DATAGRAM_BYTES = 65_507


class H264Decoder:
    """Turn pieces of an H.264 byte stream into RGB frames."""

    def __init__(self):
        import av

        self._codec = av.CodecContext.create("h264", "r")

    def feed(self, data: bytes) -> list[np.ndarray]:
        """Decode what `data` completes; returns the finished frames, each uint8 (H, W, 3) RGB."""
        import av

        frames = []
        for packet in self._codec.parse(data):
            try:
                decoded = self._codec.decode(packet)
            except av.error.InvalidDataError:
                # A packet lost in transit leaves a broken one; the decoder recovers at the next key frame.
                continue
            frames.extend(frame.to_ndarray(format="rgb24") for frame in decoded)
        return frames


class H264UdpReceiver:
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

    def __init__(self, host: str, port: int, on_frame: Callable[[np.ndarray, float], None]):
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._socket.bind((host, port))
        self._socket.settimeout(0.1)
        self.port = self._socket.getsockname()[1]
        self._on_frame = on_frame
        self._decoder = H264Decoder()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="h264-receiver", daemon=True)

    def start(self) -> "H264UdpReceiver":
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
        self._socket.close()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self._socket.recv(MAX_VIDEO_DATAGRAM_BYTES)
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                return
            arrival = time.monotonic()
            for image in self._decoder.feed(data):
                self._on_frame(image, arrival)
