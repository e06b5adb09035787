"""Writing results as JSON: one conversion of NumPy and path values, atomic files.

Every JSON file the package writes (benchmark results, reports, flight and
tracking summaries) goes through :func:`write_json`, so they all convert the
same value types the same way and a reader never sees a half-written file.
The JSON is strict: a missing number (NaN) and an infinite one are written
as ``null``, never as the ``NaN``/``Infinity`` tokens that JSON does not have.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path, PurePath

import numpy as np

from gapflyt._shared.outputs import atomic_write_bytes

__all__ = ["to_jsonable", "write_json", "dumps"]


def to_jsonable(obj):
    """Return `obj` with every value turned into a plain JSON type.

    Parameters
    ----------
    obj : object
        Nested dicts, lists and tuples of ``None``, ``bool``, ``int``,
        ``float``, ``str``, NumPy scalars, NumPy arrays and paths.

    Returns
    -------
    object
        The same structure built from ``dict``, ``list``, ``str``, ``int``,
        ``float``, ``bool`` and ``None``: NumPy scalars become their Python
        value, arrays nested lists, paths strings and tuples lists; NaN and
        infinite floats become None (strict JSON has no such numbers).
        Mapping keys keep their value (``json`` turns numbers into strings).

    Raises
    ------
    TypeError
        For any other type (a set, a dataclass, an arbitrary object): the
        value is never written as its ``repr`` by accident.
    """
    if isinstance(obj, float) or isinstance(obj, np.floating):
        return float(obj) if math.isfinite(obj) else None
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist()) if np.issubdtype(obj.dtype, np.floating) else obj.tolist()
    if isinstance(obj, PurePath):
        return str(obj)
    if isinstance(obj, Mapping):
        return {(k.item() if isinstance(k, np.generic) else k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def write_json(path, obj, indent: int = 2) -> Path:
    """Write `obj` as JSON to `path`, atomically, creating parent folders.

    The text goes to a temporary file in the same folder, which then replaces
    `path` in one step, so an interrupted run leaves the previous file (or
    none), never a truncated one.

    Parameters
    ----------
    path : str or Path
        File to write.
    obj : object
        Anything :func:`to_jsonable` accepts.
    indent : int
        Spaces per nesting level.

    Returns
    -------
    Path
        `path`.

    Raises
    ------
    TypeError
        If `obj` holds a value :func:`to_jsonable` cannot convert (nothing is
        written then).
    """
    return atomic_write_bytes(path, dumps(obj, indent).encode("utf-8"))


def dumps(obj, indent: int = 2) -> str:
    """`obj` as strict JSON text (see :func:`to_jsonable`; ``allow_nan=False`` guards it)."""
    return json.dumps(to_jsonable(obj), indent=indent, allow_nan=False, ensure_ascii=False)
