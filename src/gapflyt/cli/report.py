"""``gapflyt report``: the paper's experiments as one HTML and Markdown page.

Imported by :mod:`gapflyt.cli`, which it extends: the command registers
itself on its ``app``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from gapflyt.cli.app import _fail, _write_json, app, console, err_console
from gapflyt.errors import InvalidInputError


@app.command()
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

    if workers < 1:
        _fail(f"--workers must be at least 1, got {workers}")
    if executor not in EXECUTORS:
        _fail(f"unknown executor {executor!r}; valid: {', '.join(EXECUTORS)}")
    name = preset or ("quick" if quick else "full")
    if name not in PRESETS:
        _fail(f"unknown preset {name!r}; valid: {', '.join(PRESETS)}")
    try:
        result = build_report(out, PRESETS[name], workers=workers, executor=executor, real_dir=real_dir,
                              progress=lambda msg: err_console.print(f"[dim]{msg}[/]", highlight=False))
    except InvalidInputError as exc:
        _fail(str(exc))
    for error in result.errors:
        err_console.print(f"[yellow]warning:[/] {error['error']}", highlight=False)
    _write_json(out / "summary.json", {"html": result.html, "markdown": result.markdown, "results": result.results,
                                       "wall_s": result.wall_s, "errors": [e["error"] for e in result.errors]})
    console.print(f"wrote {result.html}, {result.markdown} and {result.results} in {result.wall_s:.0f} s", highlight=False)
