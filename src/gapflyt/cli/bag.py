"""``gapflyt bag info``: what a ROS 1 or ROS 2 bag holds, before detecting or tracking in it."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from gapflyt._shared.jsonio import write_json
from gapflyt.cli._common import JsonOutOption, console, exit_status_on_error

__all__ = ["bag_app", "bag_info"]

bag_app = typer.Typer(help="Inspect ROS 1 (.bag) and ROS 2 (.db3, .mcap) bags.", no_args_is_help=True)


def _rate(rate_hz: float | None) -> str:
    return "-" if rate_hz is None else f"{rate_hz:.2f}"


@bag_app.command("info")
def bag_info(
    bag: Annotated[Path, typer.Argument(help="A .bag, .db3 or .mcap file, or a ROS 2 bag folder.", show_default=False)],
    json_path: JsonOutOption = None,
) -> None:
    """List the topics of BAG: message type, count and mean rate (Hz), and the bag's time span."""
    from gapflyt.sources import bag_info as read_bag_info

    with exit_status_on_error():
        info = read_bag_info(bag)
    table = Table(title=escape(f"{info.path} ({info.kind}, {info.duration_s:.3f} s)"))
    for col in ("Topic", "Type", "Messages", "Rate (Hz)"):
        table.add_column(col, justify="left" if col in ("Topic", "Type") else "right")
    for row in info.table():
        table.add_row(escape(row["topic"]), escape(row["type"]), str(row["count"]), _rate(row["rate_hz"]))
    console.print(table)
    if json_path:
        write_json(json_path, {"bag": str(info.path), "kind": info.kind, "start_ns": info.start_ns,
                               "duration_s": info.duration_s, "topics": info.table()})
