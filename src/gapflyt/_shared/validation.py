"""Input checks shared by every public entry point.

They turn bad input into :class:`~gapflyt.errors.InvalidInputError` with a
message that names the argument and what is wrong, before any OpenCV call can
fail with an opaque assertion.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence

import cv2
import numpy as np

from gapflyt._shared.limits import MIN_IMAGE_SIDE_PX, check_image_size  # noqa: F401 - re-exported, its home is limits
from gapflyt.errors import InvalidInputError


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
        dimensions or channels, is complex, contains NaN/inf, or its size
        fails :func:`gapflyt._shared.limits.check_image_size` (a side below
        ``MIN_IMAGE_SIDE_PX``, too many pixels, too elongated).
    """
    if image is None:
        raise InvalidInputError(f"{name} is None, expected an image array")
    try:
        arr = np.asarray(image)
    except Exception as exc:  # pragma: no cover - exotic array-likes
        raise InvalidInputError(f"{name} cannot be converted to an array: {exc}") from exc
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise InvalidInputError(f"{name} has dtype {arr.dtype}, expected a numeric image")
    if np.issubdtype(arr.dtype, np.complexfloating):
        raise InvalidInputError(f"{name} has dtype {arr.dtype}, expected a real-valued image")
    if arr.size == 0:
        raise InvalidInputError(f"{name} is empty (shape {arr.shape})")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] not in (3, 4)):
        raise InvalidInputError(
            f"{name} has shape {arr.shape}, expected (H, W), (H, W, 3) or (H, W, 4)"
        )
    h, w = arr.shape[:2]
    # Before any conversion: a huge or needle-thin image fails here, not after minutes of work.
    check_image_size(w, h, name)
    if np.issubdtype(arr.dtype, np.floating):
        if not np.all(np.isfinite(arr)):
            raise InvalidInputError(f"{name} contains NaN or infinite values")
        lo, hi = float(arr.min()), float(arr.max())
        if lo < 0.0 or hi > 1.0:
            raise InvalidInputError(
                f"{name} is floating point with values in [{lo:.6g}, {hi:.6g}]; expected [0, 1]"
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


def check_integer(value, name: str, minimum: int | None = None, *, allow_none: bool = False) -> int | None:
    """Return `value` as an ``int``, checking that it is a whole number >= `minimum`.

    Parameters
    ----------
    value : int or None
        Any integral number (Python or NumPy); ``bool`` is refused.
    name : str
        Name of the field, used in error messages.
    minimum : int, optional
        Smallest value accepted.
    allow_none : bool
        Accept None (returned as is), e.g. for "derive a default".

    Raises
    ------
    InvalidInputError
        If `value` is not an integer (or None when allowed) or is below `minimum`.
    """
    if value is None and allow_none:
        return None
    bound = "" if minimum is None else f" >= {minimum}"
    expected = f"an integer{bound}" + (" or None" if allow_none else "")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise InvalidInputError(f"{name} must be {expected}, got {value!r}")
    if minimum is not None and value < minimum:
        raise InvalidInputError(f"{name} must be {expected}, got {value!r}")
    return int(value)


def check_real(
    value,
    name: str,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
    allow_none: bool = False,
) -> float | None:
    """Return `value` as a finite ``float`` inside the interval from `low` to `high`.

    Parameters
    ----------
    value : float or None
    name : str
        Name of the field, used in error messages.
    low, high : float, optional
        Bounds of the interval; None leaves that side unbounded.
    low_open, high_open : bool
        Exclude the bound itself (e.g. ``low=0, low_open=True`` for > 0).
    allow_none : bool
        Accept None (returned as is).

    Raises
    ------
    InvalidInputError
        If `value` is not a real number, is NaN or infinite, or lies outside
        the interval; the message names the field and the interval.
    """
    if value is None and allow_none:
        return None
    left = "(" if low_open or low is None else "["
    right = ")" if high_open or high is None else "]"
    interval = f"{left}{'-inf' if low is None else f'{low:g}'}, {'inf' if high is None else f'{high:g}'}{right}"
    expected = f"a finite number in {interval}" + (" or None" if allow_none else "")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise InvalidInputError(f"{name} must be {expected}, got {value!r}")
    v = float(value)
    inside = math.isfinite(v)
    if low is not None:
        inside = inside and (v > low if low_open else v >= low)
    if high is not None:
        inside = inside and (v < high if high_open else v <= high)
    if not inside:
        raise InvalidInputError(f"{name} must be {expected}, got {value!r}")
    return v


def check_choice(value, name: str, choices: Sequence[str]) -> str:
    """Return `value` unchanged when it is one of `choices`.

    Raises
    ------
    InvalidInputError
        Otherwise, with the valid choices in the message.
    """
    if not isinstance(value, str) or value not in choices:
        valid = ", ".join(repr(c) for c in choices)
        raise InvalidInputError(f"{name} must be one of {valid}, got {value!r}")
    return value


def check_bool(value, name: str) -> bool:
    """Return `value` when it is a ``bool`` (Python or NumPy).

    Raises
    ------
    InvalidInputError
        Otherwise (numbers and strings are refused: ``"false"`` would be true).
    """
    if not isinstance(value, (bool, np.bool_)):
        raise InvalidInputError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def check_instance(value, name: str, expected: type | tuple[type, ...]):
    """Return `value` when it is an instance of `expected`.

    Raises
    ------
    InvalidInputError
        Otherwise, naming the field, the expected type(s) and the type given.
    """
    if not isinstance(value, expected):
        types = expected if isinstance(expected, tuple) else (expected,)
        names = " or ".join(t.__name__ for t in types)
        raise InvalidInputError(f"{name} must be a {names}, got {type(value).__name__}")
    return value


def check_pair(value, name: str) -> tuple[float, float]:
    """Return `value` as two finite floats, e.g. a ``(low, high)`` range or a ``(width, height)`` size.

    Parameters
    ----------
    value : array_like, shape (2,)
    name : str
        Name of the field, used in error messages.

    Raises
    ------
    InvalidInputError
        If `value` is not two numbers or one of them is NaN or infinite.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be two numbers, got {value!r}") from exc
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be two finite numbers, got {value!r}")
    return float(arr[0]), float(arr[1])


def check_range(value, name: str, low: float | None = None, *, low_open: bool = False) -> tuple[float, float]:
    """Return `value` as a ``(low, high)`` pair of finite floats with ``low <= high``.

    Parameters
    ----------
    value : array_like, shape (2,)
    name : str
        Name of the field, used in error messages.
    low : float, optional
        Smallest value the range may start at; None leaves it unbounded.
    low_open : bool
        Exclude `low` itself (e.g. ``low=0, low_open=True`` for ranges of positive values).

    Raises
    ------
    InvalidInputError
        If `value` is not two finite numbers, is decreasing, or starts below `low`.
    """
    lo, hi = check_pair(value, name)
    below = low is not None and (lo <= low if low_open else lo < low)
    if below or lo > hi:
        bound = "" if low is None else f"{low:g} {'<' if low_open else '<='} "
        raise InvalidInputError(f"{name} must be {bound}low <= high, got {value!r}")
    return lo, hi


def check_real_tuple(
    value,
    name: str,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> tuple[float, ...]:
    """Return `value` when it is a tuple of finite numbers, each inside the interval of :func:`check_real`.

    Parameters
    ----------
    value : tuple of float
        A tuple (not a list: frozen configurations stay hashable); it may be empty.
    name : str
        Name of the field, used in error messages (an element as ``name[k]``).
    low, high, low_open, high_open
        The interval, as in :func:`check_real`.

    Raises
    ------
    InvalidInputError
        If `value` is not a tuple, or one of its elements is not a finite
        number inside the interval.
    """
    if not isinstance(value, tuple):
        raise InvalidInputError(f"{name} must be a tuple of numbers, got {value!r}")
    for k, element in enumerate(value):
        check_real(element, f"{name}[{k}]", low, high, low_open=low_open, high_open=high_open)
    return value
