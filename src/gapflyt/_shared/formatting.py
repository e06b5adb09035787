"""Numbers as the text of tables and summaries."""

from __future__ import annotations

import math
from numbers import Real

__all__ = ["MISSING", "format_number"]

#: Shown for a value that does not exist (None) or is not a number (NaN, ±inf).
MISSING = "–"


def format_number(value, digits: int = 3, unit: str = "") -> str:
    """`value` with `digits` decimals followed by `unit`, or :data:`MISSING`.

    Parameters
    ----------
    value : float, int, sequence of them, or None
        A sequence (a gap's width and height, say) is written as its
        elements joined by " × ", with `unit` once at the end.
    digits : int
        Decimals after the point.
    unit : str
        Appended as is, so it carries its own leading space (``" m"``).

    Returns
    -------
    str
        E.g. ``format_number(0.25, 2, " m") == "0.25 m"``,
        ``format_number((1, 0.5), 1, " m") == "1.0 × 0.5 m"``,
        ``format_number(None) == "–"``.
    """
    if isinstance(value, (list, tuple)):
        return " × ".join(format_number(v, digits) for v in value) + unit
    if value is None or (isinstance(value, Real) and not math.isfinite(value)):
        return MISSING
    return f"{value:.{digits}f}{unit}"
