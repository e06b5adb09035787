"""What a benchmark's output must name: machine, versions, date."""

from __future__ import annotations

import datetime as _dt
import os
import platform


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def machine_record() -> dict:
    """Machine, library versions and the date, as a JSON-ready dict.

    Returns
    -------
    dict
        ``gapflyt``, ``python``, ``numpy``, ``opencv`` (versions), ``machine``
        (CPU model, logical cores, system) and ``date`` (UTC, to the minute).
    """
    import cv2
    import numpy

    from gapflyt import __version__

    return {
        "gapflyt": __version__,
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "opencv": cv2.__version__,
        "machine": f"{_cpu_model()}, {os.cpu_count()} logical cores, {platform.system()} {platform.machine()}",
        "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
    }
