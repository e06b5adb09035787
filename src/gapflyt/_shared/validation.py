"""Input checks shared by every public entry point.

They turn bad input into :class:`~gapflyt.errors.InvalidInputError` with a
message that names the argument and what is wrong, before any OpenCV call can
fail with an opaque assertion.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from gapflyt.errors import InvalidInputError

#: Smallest image side that any stage of the pipeline accepts, in pixels.
MIN_IMAGE_SIDE_PX = 16


def as_gray_uint8(image, name: str = "image") -> np.ndarray:
    """Return `image` as a contiguous 2-D ``uint8`` array.

    Parameters
    ----------
    image : array_like, shape (H, W), (H, W, 1), (H, W, 3) or (H, W, 4)
        Gray, RGB or RGBA image. ``uint8`` is taken as is; ``uint16`` is scaled
        by 1/257; floating point images must lie in [0, 1].
    name : str
        Name of the argument, used in error messages.

    Returns
    -------
    gray : ndarray of uint8, shape (H, W)

    Raises
    ------
    InvalidInputError
        If `image` is not an array, is empty, has the wrong number of
        dimensions or channels, contains NaN/inf, or is smaller than
        ``MIN_IMAGE_SIDE_PX`` on a side.
    """
    if image is None:
        raise InvalidInputError(f"{name} is None, expected an image array")
    try:
        arr = np.asarray(image)
    except Exception as exc:  # pragma: no cover - exotic array-likes
        raise InvalidInputError(f"{name} cannot be converted to an array: {exc}") from exc
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise InvalidInputError(f"{name} has dtype {arr.dtype}, expected a numeric image")
    if arr.size == 0:
        raise InvalidInputError(f"{name} is empty (shape {arr.shape})")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] not in (3, 4)):
        raise InvalidInputError(
            f"{name} has shape {arr.shape}, expected (H, W), (H, W, 3) or (H, W, 4)"
        )
    h, w = arr.shape[:2]
    if min(h, w) < MIN_IMAGE_SIDE_PX:
        raise InvalidInputError(
            f"{name} is {h}x{w} pixels; at least {MIN_IMAGE_SIDE_PX} px per side are needed"
        )
    if np.issubdtype(arr.dtype, np.floating):
        if not np.all(np.isfinite(arr)):
            raise InvalidInputError(f"{name} contains NaN or infinite values")
        lo, hi = float(arr.min()), float(arr.max())
        if lo < 0.0 or hi > 1.0:
            raise InvalidInputError(
                f"{name} is floating point with values in [{lo:.3g}, {hi:.3g}]; expected [0, 1]"
            )
        arr = np.round(arr * 255.0).astype(np.uint8)
    elif arr.dtype == bool:
        arr = arr.astype(np.uint8) * 255
    elif arr.dtype == np.uint16:
        arr = (arr // 257).astype(np.uint8)
    elif arr.dtype != np.uint8:
        if arr.min() < 0 or arr.max() > 255:
            raise InvalidInputError(
                f"{name} has dtype {arr.dtype} with values outside [0, 255]"
            )
        arr = arr.astype(np.uint8)
    if arr.ndim == 3:
        # ITU-R BT.601 luma (0.299 R + 0.587 G + 0.114 B).
        arr = cv2.cvtColor(np.ascontiguousarray(arr[:, :, :3]), cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(arr)


def check_same_shape(arrays: Sequence[np.ndarray], names: Sequence[str]) -> None:
    """Raise :class:`InvalidInputError` unless all arrays share height and width."""
    if not arrays:
        return
    ref_shape = arrays[0].shape[:2]
    for arr, name in zip(arrays[1:], names[1:]):
        if arr.shape[:2] != ref_shape:
            raise InvalidInputError(
                f"frame sizes differ: {names[0]} is {ref_shape[0]}x{ref_shape[1]} "
                f"but {name} is {arr.shape[0]}x{arr.shape[1]} (height x width)"
            )


def as_mask(mask, name: str = "mask", shape: tuple[int, int] | None = None) -> np.ndarray:
    """Return `mask` as a 2-D boolean array (nonzero = inside).

    Raises
    ------
    InvalidInputError
        If `mask` is not 2-D, has NaN, or does not match `shape` (H, W) when given.
    """
    arr = np.asarray(mask)
    if arr.ndim == 3 and arr.shape[2] in (1, 3, 4):
        arr = arr[:, :, 0]
    if arr.ndim != 2 or arr.size == 0:
        raise InvalidInputError(f"{name} has shape {arr.shape}, expected a non-empty (H, W) mask")
    if np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} contains NaN or infinite values")
    if shape is not None and arr.shape != tuple(shape):
        raise InvalidInputError(
            f"{name} is {arr.shape[0]}x{arr.shape[1]} but {shape[0]}x{shape[1]} was expected"
        )
    return arr != 0
