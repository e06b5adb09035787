"""Read and write optical flow in the Middlebury ``.flo`` format.

Layout (little-endian, Baker et al., IJCV 2011): the float32 magic number
202021.25 (bytes ``PIEH``), int32 width, int32 height, then ``height`` rows of
``width`` interleaved float32 pairs (u, v). Values above 1e9 in magnitude mark
unknown flow.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from gapflyt.errors import InvalidInputError

#: Flow components with a larger magnitude mark unknown flow (Middlebury convention).
UNKNOWN_FLOW_THRESHOLD = 1e9

__all__ = ["UNKNOWN_FLOW_THRESHOLD", "read_flo", "write_flo", "FLO_MAGIC", "MAX_FLO_SIDE_PX"]

#: Magic number at the start of every ``.flo`` file (reads as "PIEH").
FLO_MAGIC = np.float32(202021.25)

#: Largest width or height accepted when reading; bigger headers mean a
#: corrupt or foreign file, not an image.
MAX_FLO_SIDE_PX = 100_000

_HEADER_BYTES = 12


def read_flo(path: str | os.PathLike) -> np.ndarray:
    """Read a Middlebury ``.flo`` optical-flow file.

    Parameters
    ----------
    path : str or os.PathLike
        File to read.

    Returns
    -------
    flow : ndarray of float32, shape (H, W, 2)
        ``flow[..., 0]`` is u (dx), ``flow[..., 1]`` is v (dy), in pixels.
        Unknown-flow markers (values > 1e9) are returned unchanged.

    Raises
    ------
    InvalidInputError
        If the file is missing or unreadable, has the wrong magic number, a
        non-positive or absurd size, or is truncated or has trailing bytes.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InvalidInputError(f"flow file {str(path)!r} does not exist") from None
    except OSError as exc:
        raise InvalidInputError(f"cannot read flow file {str(path)!r}: {exc.strerror or exc}") from exc
    if len(data) < _HEADER_BYTES:
        raise InvalidInputError(
            f"flow file {str(path)!r} is truncated: {len(data)} bytes, shorter than the "
            f"{_HEADER_BYTES}-byte .flo header"
        )
    magic = np.frombuffer(data, "<f4", count=1)[0]
    if magic != FLO_MAGIC:
        raise InvalidInputError(
            f"flow file {str(path)!r} is not a Middlebury .flo file: magic number is "
            f"{magic!r} (bytes {data[:4]!r}), expected {float(FLO_MAGIC)} (b'PIEH')"
        )
    width, height = (int(v) for v in np.frombuffer(data, "<i4", count=2, offset=4))
    if not (0 < width <= MAX_FLO_SIDE_PX and 0 < height <= MAX_FLO_SIDE_PX):
        raise InvalidInputError(
            f"flow file {str(path)!r} declares an impossible size {width}x{height} "
            f"(width x height; each side must be 1..{MAX_FLO_SIDE_PX})"
        )
    expected = _HEADER_BYTES + 8 * width * height
    if len(data) != expected:
        problem = "truncated" if len(data) < expected else "longer than its header says"
        raise InvalidInputError(
            f"flow file {str(path)!r} is {problem}: {len(data)} bytes, but a "
            f"{width}x{height} field needs {expected}"
        )
    flow = np.frombuffer(data, "<f4", offset=_HEADER_BYTES).reshape(height, width, 2)
    # Native-endian, writable copy: callers expect an ordinary array.
    return flow.astype(np.float32)


def write_flo(path: str | os.PathLike, flow) -> None:
    """Write a flow field as a Middlebury ``.flo`` file.

    Parameters
    ----------
    path : str or os.PathLike
        Destination; overwritten if it exists. The parent folder must exist.
    flow : array_like, shape (H, W, 2)
        Flow in pixels, ``[..., 0]`` = u (dx), ``[..., 1]`` = v (dy). Stored as
        float32; use values > 1e9 to mark unknown flow.

    Raises
    ------
    InvalidInputError
        If `flow` is not a non-empty numeric (H, W, 2) array or the file
        cannot be written.
    """
    arr = np.asarray(flow)
    if arr.dtype == object or not np.issubdtype(arr.dtype, np.number):
        raise InvalidInputError(f"flow has dtype {arr.dtype}, expected a numeric array")
    if arr.ndim != 3 or arr.shape[2] != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise InvalidInputError(f"flow has shape {arr.shape}, expected a non-empty (H, W, 2) array")
    height, width = arr.shape[:2]
    header = FLO_MAGIC.astype("<f4").tobytes() + np.array([width, height], "<i4").tobytes()
    payload = np.ascontiguousarray(arr, dtype="<f4").tobytes()
    try:
        Path(path).write_bytes(header + payload)
    except OSError as exc:
        raise InvalidInputError(f"cannot write flow file {str(path)!r}: {exc.strerror or exc}") from exc
