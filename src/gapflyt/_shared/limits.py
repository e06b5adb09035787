"""Limits on the size of the work one call may ask for: their one home.

Each limit bounds memory or time so that a mistyped option (``--width
100000``) or a hostile input fails at once with a message in the user's
units, instead of filling the memory or running for hours. The checks run
before any rendering, reading or flow.

Limits
------
:data:`MAX_IMAGE_SIDE_PX`, :data:`MAX_IMAGE_PIXELS`
    Frame size: 4K UHD (3840×2160) and DCI 4K (4096×2160) fit, 8K does not.
:data:`MAX_ASPECT_RATIO`
    Long side over short side. The detector brings the short side up to its
    analysis size, so a 16×2500 strip would be upsampled to 192×30000.
:data:`MAX_SCAN_FRAMES`
    N, scan frames besides the reference: each holds one dense flow field.
:data:`MAX_SEQUENCE_FRAMES`, :data:`MAX_SEQUENCE_PIXELS`
    Frames of a rendered approach, and frames × pixels per frame (the
    rendered approach and its overlay video live in memory).
:data:`MAX_TRIALS`
    Trials (or sequences) of one benchmark run.
:data:`MAX_WORKERS_PER_CPU`
    Worker processes per logical CPU (:func:`max_workers`).
"""

from __future__ import annotations

import os

from gapflyt.errors import InvalidInputError

__all__ = [
    "MIN_IMAGE_SIDE_PX", "MAX_IMAGE_SIDE_PX", "MAX_IMAGE_PIXELS", "MAX_ASPECT_RATIO", "MAX_SCAN_FRAMES",
    "MAX_SEQUENCE_FRAMES", "MAX_SEQUENCE_PIXELS", "MAX_TRIALS", "MAX_WORKERS_PER_CPU",
    "max_workers", "format_size", "check_image_size", "check_count", "check_workers", "check_sequence_size",
]

#: Smallest image side that any stage of the pipeline accepts, pixels.
MIN_IMAGE_SIDE_PX = 16
#: Largest image side, pixels.
MAX_IMAGE_SIDE_PX = 8192
#: Largest image area, pixels (4096×4096, 16.8 Mpx).
MAX_IMAGE_PIXELS = 4096 * 4096
#: Largest ratio of the long to the short image side.
MAX_ASPECT_RATIO = 8.0
#: Most scan frames besides the reference in one detection.
MAX_SCAN_FRAMES = 32
#: Most frames of one rendered approach (a minute at 30 Hz).
MAX_SEQUENCE_FRAMES = 1800
#: Most frames × pixels of one rendered approach (600 frames of 576×384, ~400 MB of RGB).
MAX_SEQUENCE_PIXELS = 600 * 576 * 384
#: Most trials or sequences of one benchmark run.
MAX_TRIALS = 100_000
#: Worker processes allowed per logical CPU.
MAX_WORKERS_PER_CPU = 4


def max_workers() -> int:
    """The most worker processes one run may start: :data:`MAX_WORKERS_PER_CPU` per logical CPU."""
    return MAX_WORKERS_PER_CPU * (os.cpu_count() or 1)


def format_size(width: int, height: int) -> str:
    """An image size as ``W×H``, the order the command line takes it in."""
    return f"{width}×{height}"


def check_image_size(width, height, what: str = "image") -> tuple[int, int]:
    """Check an image size (W, H) against the limits before any work is done.

    Parameters
    ----------
    width, height : int
        Pixels.
    what : str
        What the size belongs to, as the user knows it (``"--width × --height"``,
        ``"frame a.png"``), for the message.

    Returns
    -------
    (int, int)
        `width`, `height`.

    Raises
    ------
    InvalidInputError
        If a side is not an integer, is below :data:`MIN_IMAGE_SIDE_PX` or above
        :data:`MAX_IMAGE_SIDE_PX`, the area exceeds :data:`MAX_IMAGE_PIXELS` or
        the aspect ratio :data:`MAX_ASPECT_RATIO`.
    """
    for side in (width, height):
        if isinstance(side, bool) or not hasattr(side, "__index__"):
            raise InvalidInputError(f"{what}: sides must be integers (pixels), got {width!r}×{height!r}")
    width, height = int(width), int(height)
    size = format_size(width, height)
    if min(width, height) < MIN_IMAGE_SIDE_PX:
        raise InvalidInputError(f"{what} is {size} px; each side must be at least {MIN_IMAGE_SIDE_PX} px")
    if max(width, height) > MAX_IMAGE_SIDE_PX:
        raise InvalidInputError(f"{what} is {size} px; each side must be at most {MAX_IMAGE_SIDE_PX} px")
    if width * height > MAX_IMAGE_PIXELS:
        raise InvalidInputError(
            f"{what} is {size} px ({width * height / 1e6:.1f} Mpx); at most {MAX_IMAGE_PIXELS / 1e6:.1f} Mpx "
            f"(e.g. 4096×4096 or 3840×2160) are supported"
        )
    if max(width, height) > MAX_ASPECT_RATIO * min(width, height):
        raise InvalidInputError(
            f"{what} is {size} px, {max(width, height) / min(width, height):.1f}:1; the long side may be at most "
            f"{MAX_ASPECT_RATIO:g} times the short one"
        )
    return width, height


def check_count(value, name: str, minimum: int, maximum: int) -> int:
    """Return `value` when it is an integer in [`minimum`, `maximum`] (a frame or trial count, a seed).

    Raises
    ------
    InvalidInputError
        Otherwise, naming `name` (e.g. ``"--n-frames"``) and the bounds.
    """
    if isinstance(value, bool) or not hasattr(value, "__index__"):
        raise InvalidInputError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if not minimum <= value <= maximum:
        raise InvalidInputError(f"{name} must be in {minimum}..{maximum}, got {value}")
    return value


def check_workers(value, name: str = "workers") -> int:
    """Return `value` when it is a worker count in 1..:func:`max_workers`.

    Raises
    ------
    InvalidInputError
        Otherwise; the message gives the bound and the CPU count behind it.
    """
    if isinstance(value, bool) or not hasattr(value, "__index__"):
        raise InvalidInputError(f"{name} must be an integer, got {value!r}")
    value, bound = int(value), max_workers()
    if not 1 <= value <= bound:
        raise InvalidInputError(f"{name} must be in 1..{bound} ({MAX_WORKERS_PER_CPU} per logical CPU, "
                                f"{os.cpu_count() or 1} here), got {value}")
    return value


def check_sequence_size(n_frames, width, height, name: str = "frames", what: str = "image") -> int:
    """Check the frame count of a rendered sequence of `width` × `height` frames.

    Raises
    ------
    InvalidInputError
        If the frame size fails :func:`check_image_size`, `n_frames` is not in
        2..:data:`MAX_SEQUENCE_FRAMES`, or frames × pixels exceeds
        :data:`MAX_SEQUENCE_PIXELS`; the message gives the most frames at this size.
    """
    width, height = check_image_size(width, height, what)
    n_frames = check_count(n_frames, name, 2, MAX_SEQUENCE_FRAMES)
    most = max(2, min(MAX_SEQUENCE_FRAMES, MAX_SEQUENCE_PIXELS // (width * height)))
    if n_frames > most:
        raise InvalidInputError(f"{name} must be at most {most} at {format_size(width, height)} px "
                                f"(at most {MAX_SEQUENCE_PIXELS / 1e6:.0f} Mpx in all), got {n_frames}")
    return n_frames
