"""Writing results as JSON: one conversion of NumPy and path values, atomic files.

Every JSON file the package writes (benchmark results, reports, flight and
tracking summaries) goes through :func:`write_json`, so they all convert the
same value types the same way and a reader never sees a half-written file.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path, PurePath

import numpy as np

__all__ = ["to_jsonable", "write_json"]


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
        value, arrays nested lists, paths strings and tuples lists. Mapping
        keys keep their value (``json`` turns numbers into strings).

    Raises
    ------
    TypeError
        For any other type (a set, a dataclass, an arbitrary object): the
        value is never written as its ``repr`` by accident.
    """
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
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
    path = Path(path)
    text = json.dumps(to_jsonable(obj), indent=indent)
    path.parent.mkdir(parents=True, exist_ok=True)
    # Same folder, so the rename cannot cross file systems; the process id keeps
    # parallel workers writing the same name apart.
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
