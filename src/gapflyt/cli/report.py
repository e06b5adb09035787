"""``gapflyt report``: the paper's experiments as one HTML and Markdown page."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from gapflyt._shared.jsonio import write_json
from gapflyt.cli._common import (
    check_output_folder_option,
    check_workers_option,
    console,
    err_console,
    exit_on_interrupt,
    exit_status_on_error,
    fail,
)

__all__ = ["report"]


def report(
    out: Annotated[Path, typer.Option(help="Output folder: report.html, report.md, results.json, figures/.")] = Path("gapflyt-report"),
    quick: Annotated[bool, typer.Option("--quick", help="Small trial counts (within 5 minutes on 2 cores).")] = False,
    executor: Annotated[str, typer.Option(help="Where trials run: local (processes) or ray (needs gapflyt[ray]).")] = "local",
    workers: Annotated[int, typer.Option(help="Parallel trials (processes, or CPUs of a local Ray).")] = 2,
    preset: Annotated[str, typer.Option(hidden=True, help="Run preset: full, quick or tiny (tests).")] = "",
    real_dir: Annotated[Path, typer.Option(help="Folder of the real frames (section skipped when absent).")] = Path(
        "../shared/data/gapflyt-real/scene-b"),
) -> None:
    """Run the experiment suite (Tables II–III, flight, sweeps, textures, real frames) and write the report."""
    from gapflyt.bench.executor import EXECUTORS
    from gapflyt.report.build import build_report
    from gapflyt.report.config import PRESETS

    check_workers_option(workers)
    check_output_folder_option(out, "--out")
    if executor not in EXECUTORS:
        fail(f"unknown executor {executor!r}; valid: {', '.join(EXECUTORS)}")
    name = preset or ("quick" if quick else "full")
    if name not in PRESETS:
        fail(f"unknown preset {name!r}; valid: {', '.join(PRESETS)}")
    with exit_on_interrupt(), exit_status_on_error():
        result = build_report(out, PRESETS[name], workers=workers, executor=executor, real_dir=real_dir,
                              progress=lambda msg: err_console.print(f"[dim]{escape(msg)}[/]", highlight=False))
    for error in result.errors:
        err_console.print(f"[yellow]warning:[/] {escape(error['error'])}", highlight=False)
    write_json(out / "summary.json", {"html": result.html, "markdown": result.markdown, "results": result.results,
                                      "wall_s": result.wall_s, "errors": [e["error"] for e in result.errors]})
    console.print(escape(f"wrote {result.html}, {result.markdown} and {result.results} in {result.wall_s:.0f} s"),
                  highlight=False)
