"""H.264 encoding of the peer's camera frames and their split into datagrams, as a Tello streams them."""

from __future__ import annotations

from fractions import Fraction

import numpy as np

__all__ = ["TELLO_BITRATE_BPS", "TELLO_VIDEO_CHUNK_BYTES", "H264Encoder", "datagrams"]

#: Payload of one video datagram of a Tello, bytes.
TELLO_VIDEO_CHUNK_BYTES = 1460
#: The loopback Tello's cap on its video rate, bits per second. A Tello's encoder is rate-controlled (its app's protocol
#: sets 1, 1.5, 2, 3 or 4 Mbps, or automatic, for 960x720 at 30 Hz): at most its top rate. A 2 Mbps budget (~5
#: datagrams a frame) lost too much detail: TS2P measured seed 0's gap too small 3 times in 3, passing without the cap.
TELLO_BITRATE_BPS = 4_000_000
#: Rate-control buffer, seconds of the cap (room for a key frame: the cap acts on the sustained rate).
RATE_BUFFER_S = 0.25
#: An access unit delimiter NAL (start code, type 9, any slice type). Sent after each frame, it starts the next
#: access unit, so a receiver's parser completes the frame at once instead of one frame later.
ACCESS_UNIT_DELIMITER = b"\x00\x00\x00\x01\x09\xf0"


class H264Encoder:
    """Encode RGB frames into an H.264 Annex B byte stream (libx264, low latency).

    Parameters
    ----------
    width, height : int
        Frame size, pixels (even).
    rate_hz : float
        Frame rate, Hz.
    key_frame_interval : int
        Frames between key frames (a receiver that lost data recovers at the next).
    bitrate_bps : int or None
        Cap on the rate, bits per second, over a buffer of :data:`RATE_BUFFER_S`; below it the quality is x264's
        CRF 23 as without a cap (None), whose rate grows with the scene's texture (7 Mbps on busy scenes).
    """

    def __init__(self, width: int, height: int, rate_hz: float, key_frame_interval: int = 15,
                 bitrate_bps: int | None = None):
        import av

        self._codec = av.CodecContext.create("libx264", "w")
        self._codec.width, self._codec.height = int(width), int(height)
        self._codec.pix_fmt = "yuv420p"
        self._codec.time_base = Fraction(1, max(1, int(round(rate_hz))))
        self._codec.gop_size = int(key_frame_interval)
        options = {"preset": "ultrafast", "tune": "zerolatency"}
        if bitrate_bps is not None:
            # Constant quality as without a cap, the rate capped by the VBV (below the cap nothing changes).
            kbps = max(1, int(bitrate_bps) // 1000)
            options["x264-params"] = f"crf=23:vbv-maxrate={kbps}:vbv-bufsize={max(1, int(kbps * RATE_BUFFER_S))}"
        self._codec.options = options
        self._index = 0
        self._key_wanted = False
        #: True when the last encoded frame is a key frame (decodes on its own).
        self.last_was_key = False

    def request_key_frame(self) -> None:
        """Make the next frame a key frame (a receiver lost data and asked for one)."""
        self._key_wanted = True

    def encode(self, image: np.ndarray) -> bytes:
        """The bytes of one RGB uint8 (H, W, 3) frame (may be empty while the encoder buffers)."""
        import av

        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24").reformat(format="yuv420p")
        frame.pts = self._index
        self._index += 1
        if self._key_wanted:
            frame.pict_type = av.video.frame.PictureType.I
            self._key_wanted = False
        packets = self._codec.encode(frame)
        self.last_was_key = any(packet.is_keyframe for packet in packets)
        data = b"".join(bytes(packet) for packet in packets)
        return data + ACCESS_UNIT_DELIMITER if data else data


def datagrams(data: bytes, size: int = TELLO_VIDEO_CHUNK_BYTES) -> list[bytes]:
    """`data` cut into pieces of at most `size` bytes."""
    return [data[i:i + size] for i in range(0, len(data), size)]
