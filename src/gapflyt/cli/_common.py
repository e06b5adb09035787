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
``EXIT_INTERRUPTED`` (130)
    Ctrl-C (128 + SIGINT, the shell's convention); a benchmark writes the
    trials done so far to its ``--json`` file, marked ``"partial": true``.

Options are checked before any work, output paths included
(:func:`check_output_file_option`, :func:`check_output_folder_option`), so a
bad value costs nothing and exits 2 with a message in the option's units.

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

from gapflyt._shared import limits
from gapflyt._shared.jsonio import write_json
from gapflyt._shared.outputs import atomic_write_bytes, check_output_file, check_output_folder, remove_stale
from gapflyt.errors import GapflytError, NoGapFoundError

__all__ = [
    "EXIT_OK", "EXIT_MISSION_FAILED", "EXIT_BAD_INPUT", "EXIT_NO_GAP", "EXIT_INTERRUPTED", "MAX_SEED",
    "console", "err_console", "fail", "no_gap", "exit_status_on_error", "exit_on_interrupt", "output_folder",
    "progress_bar", "check_output_file_option", "check_output_folder_option", "check_size_options",
    "check_count_option", "check_seed_option", "check_workers_option", "check_output_files", "write_outputs",
    "ImageWidthOption", "ImageHeightOption", "JsonOutOption",
]

EXIT_OK = 0
EXIT_MISSION_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_NO_GAP = 3
EXIT_INTERRUPTED = 130
#: Largest seed an option takes (NumPy seeds are unbounded, JSON readers' integers are not).
MAX_SEED = 2**53 - 1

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


def output_folder(path: Path, what: str = "output folder") -> Path:
    """Create the output folder `path` (and its parents); exit with ``EXIT_BAD_INPUT`` where it cannot be one."""
    check_output_folder_option(path, what)
    path.mkdir(parents=True, exist_ok=True)
    return path


def check_output_file_option(path: Path | None, option: str) -> Path | None:
    """Before any work: exit with ``EXIT_BAD_INPUT`` unless the file of `option` can be written (None passes)."""
    if path is not None:
        with exit_status_on_error():
            check_output_file(path, option)
    return path


def check_output_folder_option(path: Path, option: str) -> Path:
    """Before any work: exit with ``EXIT_BAD_INPUT`` unless `path` is, or can be created as, a writable folder."""
    with exit_status_on_error():
        return check_output_folder(path, option)


def check_output_files(**paths: Path | None) -> None:
    """Before any work: :func:`check_output_file_option` for each ``out_json=PATH`` (option ``--out-json``)."""
    for name, path in paths.items():
        check_output_file_option(path, "--" + name.replace("_", "-"))


def write_outputs(outputs: list[tuple[Path | None, Callable[[], bytes] | None]]) -> None:
    """Write every output of a run, or none of them.

    Parameters
    ----------
    outputs : list of (path, encode)
        ``encode()`` gives the file's bytes; all are encoded before the first
        file is written, so an encoding failure leaves every file as it was.
        Each file is then written atomically. An `encode` of None means the
        run has no such output (e.g. no mask when no gap was found): a file
        an earlier run left at `path` is removed rather than left beside this
        run's files. A `path` of None (option not given) is skipped.
    """
    with exit_status_on_error("nothing written: "):
        encoded = [(path, None if encode is None else encode()) for path, encode in outputs if path is not None]
    for path, data in encoded:
        try:
            if data is None:
                remove_stale(path)
            else:
                atomic_write_bytes(path, data)
        except OSError as exc:
            fail(f"cannot write {path}: {exc.strerror or exc}")


def check_size_options(width: int, height: int) -> None:
    """Exit with ``EXIT_BAD_INPUT`` unless ``--width`` × ``--height`` is within the image limits."""
    with exit_status_on_error():
        limits.check_image_size(width, height, "--width × --height")


def check_count_option(value: int, option: str, minimum: int, maximum: int) -> int:
    """Exit with ``EXIT_BAD_INPUT`` unless `value` lies in `minimum`..`maximum`."""
    with exit_status_on_error():
        return limits.check_count(value, option, minimum, maximum)


def check_seed_option(value: int, option: str = "--seed", count: int = 1) -> int:
    """Exit with ``EXIT_BAD_INPUT`` unless the `count` seeds from `value` are in 0..:data:`MAX_SEED`."""
    if isinstance(value, int) and value < 0:
        fail(f"{option} must be a seed >= 0, got {value}")
    return check_count_option(value, option, 0, MAX_SEED - max(count, 1) + 1)


def check_workers_option(workers: int) -> int:
    """Exit with ``EXIT_BAD_INPUT`` unless ``--workers`` is in 1..4 × the logical CPUs."""
    with exit_status_on_error():
        return limits.check_workers(workers, "--workers")


@contextlib.contextmanager
def exit_on_interrupt(json_path: Path | None = None, wrap: Callable[[dict], dict] | None = None) -> Iterator[None]:
    """Turn Ctrl-C in a ``with`` block into exit status ``EXIT_INTERRUPTED`` (130), quickly and cleanly.

    The benchmarks raise :class:`~gapflyt.bench.executor.TrialsInterrupted`
    after stopping their workers; its ``partial`` summary (the trials done,
    ``"partial": true``) goes to `json_path` when one is given.

    Parameters
    ----------
    json_path : Path, optional
        The command's ``--json`` file.
    wrap : callable, optional
        Builds the JSON object from the partial summary (e.g. a sweep's
        finished speeds around it).
    """
    try:
        yield
    except KeyboardInterrupt as exc:
        partial = getattr(exc, "partial", None)
        note = "interrupted"
        if partial is not None:
            note += f" after {partial.get('trials', 0)} of {partial.get('trials_requested', '?')} trials"
            if json_path is not None:
                write_json(json_path, wrap(partial) if wrap else partial)
                note += f"; the trials done are in {json_path}"
        err_console.print(escape(note), highlight=False)
        raise typer.Exit(EXIT_INTERRUPTED) from None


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


ResumeOption = Annotated[Optional[Path], typer.Option(
    "--resume", help="Continue from the JSON an interrupted run of the same benchmark wrote: its trials are kept, "
                     "only the missing seeds run.", show_default=False)]


def resumed_trials(path: Path | None, seeds, config: dict, *, speed_mps: float | None = None) -> dict:
    """The finished trials of ``--resume PATH`` by seed ({} without one); exit 2 for a file that does not fit."""
    if path is None:
        return {}
    from gapflyt.bench.resume import load_resume

    with exit_status_on_error():
        return load_resume(path, seeds=seeds, config=config, speed_mps=speed_mps)
