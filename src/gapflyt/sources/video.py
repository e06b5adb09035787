"""Video files (MP4, AVI, MKV, ...) as a frame source, decoded with PyAV; and writing them."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import av
import numpy as np

from gapflyt._shared.validation import check_real
from gapflyt.errors import InvalidInputError
from gapflyt.sources.frame import Frame
from gapflyt.sources.selection import FrameSelection, select

__all__ = ["VIDEO_SUFFIXES", "VideoInfo", "open_video", "video_info", "probe_video", "read_video_frames",
           "write_video", "default_video_codec"]

#: File name endings opened as videos (lower case).
VIDEO_SUFFIXES = (".mp4", ".m4v", ".mov", ".avi", ".mkv", ".webm")


@dataclass(frozen=True)
class VideoInfo:
    """What a video's container says about its first video stream.

    Attributes
    ----------
    width, height : int
        Frame size, pixels.
    frame_rate_hz : float or None
        Average frame rate, when the container gives one.
    frames : int or None
        Frame count, when the container gives one (0 from the container is None).
    duration_s : float or None
    codec : str
    """

    width: int
    height: int
    frame_rate_hz: float | None
    frames: int | None
    duration_s: float | None
    codec: str


def open_video(path):
    """`path` opened with PyAV (a container holding a video stream); close it when done.

    Raises
    ------
    InvalidInputError
        If the file is missing, not a video (FFmpeg's error, named), or has no video stream.
    """
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"video file not found: {path}")
    try:
        container = av.open(str(path))
    except av.FFmpegError as exc:
        raise InvalidInputError(f"cannot open {path} as a video (corrupt or unsupported file): {exc}") from exc
    if not container.streams.video:
        container.close()
        raise InvalidInputError(f"{path} holds no video stream")
    return container


@contextmanager
def _open_video(path: Path, container=None):
    """An open container of `path` (`container` if given, else opened now), closed on leaving."""
    container = open_video(path) if container is None else container
    try:
        yield container
    finally:
        container.close()


def video_info(container) -> VideoInfo:
    """What an open container says about its first video stream (nothing decoded)."""
    stream = container.streams.video[0]
    rate = float(stream.average_rate) if stream.average_rate else None
    duration = float(stream.duration * stream.time_base) if stream.duration else None
    if duration is None and container.duration:
        duration = container.duration / av.time_base
    return VideoInfo(
        width=int(stream.codec_context.width), height=int(stream.codec_context.height),
        frame_rate_hz=rate, frames=int(stream.frames) or None, duration_s=duration,
        codec=stream.codec_context.name,
    )


def probe_video(path) -> VideoInfo:
    """Read a video's size, rate, frame count and duration without decoding it.

    Raises
    ------
    InvalidInputError
        If the file is missing, not a video, or has no video stream.
    """
    with _open_video(Path(path)) as container:
        return video_info(container)


def _decoded(container, path: Path) -> Iterator[tuple[int, float | None, object]]:
    """Every frame of the first video stream as selection candidates.

    Each is ``(index, time_s, (index, time_s, av.VideoFrame))``.
    """
    stream = container.streams.video[0]
    stream.thread_type = "AUTO"  # frame threads: decoding is most of the reading cost
    rate = float(stream.average_rate) if stream.average_rate else None
    index = 0
    try:
        for index, vframe in enumerate(container.decode(stream)):
            time_s = vframe.time
            if time_s is None and rate:
                time_s = index / rate  # no pts: assume a constant rate
            time_s = None if time_s is None else float(time_s)
            yield index, time_s, (index, time_s, vframe)
    except av.FFmpegError as exc:
        raise InvalidInputError(f"{path} is corrupt: decoding failed after {index} frames: {exc}") from exc


def read_video_frames(path, selection: FrameSelection, container=None) -> Iterator[Frame]:
    """Decode the selected frames of a video as RGB frames, one at a time.

    Every frame is decoded in order (no seeking), so indices are exact frame
    numbers even in variable-rate files; frames outside the selection are not
    converted to arrays, and decoding stops after the last selected frame.
    ``time_s`` is the frame's presentation time, pts × time_base, seconds.
    `container`, an unread one from :func:`open_video`, saves opening the
    file again; it is closed when the reading ends.

    Raises
    ------
    InvalidInputError
        Missing or corrupt file, no video stream, or a selection that starts
        past the end of the video.
    """
    path = Path(path)
    with _open_video(path, container) as container:
        for index, time_s, vframe in select(selection, _decoded(container, path), f"the video {path.name}"):
            image = vframe.to_ndarray(format="rgb24")
            yield Frame(index=index, time_s=time_s, image=np.ascontiguousarray(image),
                        name=f"{path.name}#{index}")


def write_video(path, images, frame_rate_hz: float = 30.0, codec: str | None = None,
                bit_rate: int | None = None) -> Path:
    """Encode RGB uint8 images (H, W, 3), all of one size, as a video file.

    Parameters
    ----------
    path : str or Path
        Its ending picks the container (``.mp4``, ``.avi``, ``.mkv``).
    images : iterable of ndarray
    frame_rate_hz : float
        Constant frame rate (> 0), so frame ``i`` has time ``i / frame_rate_hz``.
    codec : str, optional
        Default: H.264 where this FFmpeg build has an encoder, else MPEG-4 part 2.
    bit_rate : int, optional
        Bits per second; default: the encoder's own.

    Returns
    -------
    Path
    """
    from fractions import Fraction

    path = Path(path)
    rate = Fraction(check_real(frame_rate_hz, "frame_rate_hz", 0.0, low_open=True)).limit_denominator(1001)
    codec = codec or default_video_codec()
    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), mode="w") as container:
        stream = None
        for i, image in enumerate(images):
            img = np.asarray(image)
            if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
                raise InvalidInputError(f"video frame {i} must be RGB uint8 (H, W, 3), got {img.dtype} {img.shape}")
            if stream is None:
                stream = container.add_stream(codec, rate=rate)
                stream.width, stream.height = img.shape[1], img.shape[0]
                stream.pix_fmt = "yuv420p"
                if bit_rate:
                    stream.bit_rate = int(bit_rate)
            container.mux(stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")))
        if stream is None:
            raise InvalidInputError("no image to write as a video")
        container.mux(stream.encode())
    return path


def default_video_codec() -> str:
    """``"h264"`` when FFmpeg can encode it here, else ``"mpeg4"``."""
    for name in ("libx264", "h264", "mpeg4"):
        try:
            if av.codec.Codec(name, "w"):
                return name
        except Exception:  # noqa: BLE001 - PyAV raises several kinds for a missing encoder
            continue
    raise InvalidInputError("this FFmpeg build has neither an H.264 nor an MPEG-4 encoder")
