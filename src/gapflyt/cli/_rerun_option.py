"""The ``--rerun FILE.rrd`` option of ``detect``, ``track``, ``fly`` and ``replay`` (:mod:`gapflyt.viz.rerun`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from gapflyt.cli._common import check_output_file_option, exit_status_on_error

__all__ = ["RerunOption", "rerun_log"]

RerunOption = Annotated[Optional[Path], typer.Option(
    "--rerun", help="Log the run to an offline rerun recording FILE.rrd (open it with `rerun FILE.rrd`; "
                    "needs gapflyt[rerun]).", show_default=False)]


def rerun_log(path: Path | None, application: str):
    """Before any work: a :class:`~gapflyt.viz.rerun.RerunLog` for `path` (None without the option).

    Exits 2 with a message naming the extra when rerun-sdk is missing, or when `path` cannot be written.
    """
    if path is None:
        return None
    from gapflyt.viz.rerun import RerunLog

    check_output_file_option(path, "--rerun")
    with exit_status_on_error():
        return RerunLog(path, application)
