"""What every command of the ``gapflyt`` tool shares: consoles, exit statuses, progress.

Exit statuses
-------------
``EXIT_OK`` (0)
    Success.
``EXIT_MISSION_FAILED`` (1)
    ``gapflyt fly``: the vehicle did not pass through the gap.
``EXIT_BAD_INPUT`` (2)
    Bad input, with a message naming the problem
    (:class:`~gapflyt.errors.InvalidInputError` and other library errors).
``EXIT_NO_GAP`` (3)
    No gap found, with a one-line reason (:class:`~gapflyt.errors.NoGapFoundError`).

Every text that can hold user input (a path, a method name, a library
message) is escaped before rich prints it, so ``cam[left]/f.png`` prints as
typed rather than as markup.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated, NoReturn, Optional

import typer
from rich.console import Console
from rich.markup import escape

from gapflyt.errors import GapflytError, NoGapFoundError

__all__ = [
    "EXIT_OK", "EXIT_MISSION_FAILED", "EXIT_BAD_INPUT", "EXIT_NO_GAP", "console", "err_console",
    "fail", "no_gap", "exit_status_on_error", "output_folder", "progress_bar",
    "ImageWidthOption", "ImageHeightOption", "JsonOutOption",
]

EXIT_OK = 0
EXIT_MISSION_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_NO_GAP = 3

#: Results go to standard output, messages and progress bars to standard error.
console = Console(soft_wrap=True)
err_console = Console(stderr=True, soft_wrap=True)

# Options several commands share, spelled once.
ImageWidthOption = Annotated[int, typer.Option(help="Image width, px.")]
ImageHeightOption = Annotated[int, typer.Option(help="Image height, px.")]
JsonOutOption = Annotated[Optional[Path], typer.Option("--json", help="Write the results as JSON.")]


def fail(message: str, code: int = EXIT_BAD_INPUT) -> NoReturn:
    """Print ``error: <message>`` on standard error and exit with `code`."""
    err_console.print(f"[bold red]error:[/] {escape(message)}", highlight=False)
    raise typer.Exit(code)


def no_gap(reason: str) -> NoReturn:
    """Print why no gap was found on standard error and exit with ``EXIT_NO_GAP``."""
    err_console.print(escape(reason), highlight=False)
    raise typer.Exit(EXIT_NO_GAP)


@contextlib.contextmanager
def exit_status_on_error(context: str = "") -> Iterator[None]:
    """Turn the library errors raised in a ``with`` block into exit statuses.

    :class:`~gapflyt.errors.NoGapFoundError` exits with ``EXIT_NO_GAP`` and
    its message; every other :class:`~gapflyt.errors.GapflytError` (bad input
    above all) exits with ``EXIT_BAD_INPUT`` and ``error: <context><message>``.

    Parameters
    ----------
    context : str
        Put before the library's message, e.g. ``"cannot start tracking: "``.
    """
    try:
        yield
    except NoGapFoundError as exc:
        no_gap(str(exc))
    except GapflytError as exc:
        fail(f"{context}{exc}")


def output_folder(path: Path) -> Path:
    """Create the output folder `path` (and its parents); exit with ``EXIT_BAD_INPUT`` if it is a file."""
    if path.exists() and not path.is_dir():
        fail(f"output folder {path} exists and is not a folder")
    path.mkdir(parents=True, exist_ok=True)
    return path


@contextlib.contextmanager
def progress_bar(description: str, total: int) -> Iterator[Callable[[object], None]]:
    """A progress bar on standard error for a ``with`` block of `total` steps.

    Yields
    ------
    advance : callable
        Call it with anything (a trial's result, say) after each step; it fits
        the ``on_result`` argument of the benchmarks.
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    columns = ("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=err_console) as progress:
        task = progress.add_task(escape(description), total=total)
        yield lambda _result=None: progress.advance(task)
