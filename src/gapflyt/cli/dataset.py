"""``gapflyt bench dataset`` and ``bench invariance``: detection on any folder of labelled scenes."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from gapflyt._shared.formatting import format_number
from gapflyt._shared.jsonio import write_json
from gapflyt.cli._common import (
    JsonOutOption,
    check_count_option,
    check_output_file_option,
    check_workers_option,
    console,
    exit_on_interrupt,
    exit_status_on_error,
    progress_bar,
)
from gapflyt.cli._detection_options import PresetOption, detection_params

__all__ = ["bench_dataset", "bench_invariance"]

_EXIT_NAMES = {0: "found", 2: "bad input", 3: "no gap"}


def _fraction(value) -> str:
    return "–" if value is None else format_number(value, 3)


def _print_rows(rows: list[dict]) -> None:
    table = Table(title="Labelled scenes")
    for column in ("scene", "expect", "exit", "coverage", "outside px", "IoU", "ms", "pass"):
        table.add_column(column, justify="left" if column in ("scene", "expect", "exit") else "right")
    for r in rows:
        table.add_row(escape(r["name"]), r["expect"], _EXIT_NAMES.get(r["exit_class"], str(r["exit_class"])),
                      _fraction(r["coverage"]), str(r["outside_px"]), _fraction(r["iou"]),
                      format_number(r["ms"], 1), "yes" if r["passed"] else "NO")
    console.print(table)


def _print_provenance(result: dict) -> None:
    m = result["machine"]
    console.print(escape(f"{result['dataset']}; {m['machine']}; gapflyt {m['gapflyt']}, OpenCV {m['opencv']}; "
                         f"{m['date']}"), highlight=False)


def _run_on_scenes(folder: Path, preset: str | None, workers: int, json_path: Path | None, run) -> dict:
    """``run(params, on_result)`` over the scenes of `folder` behind a progress bar: its result, `preset` noted.

    Bad options and bad scenes exit with ``EXIT_BAD_INPUT`` before any detection; Ctrl-C writes the
    scenes done to `json_path`.
    """
    from gapflyt.bench.dataset import list_scenes

    check_workers_option(workers)
    check_output_file_option(json_path, "--json")
    params = detection_params(preset)
    with exit_status_on_error():
        total = len(list_scenes(folder))
    with exit_on_interrupt(json_path), progress_bar(f"{folder.name or folder}", total) as advance, \
            exit_status_on_error():
        result = run(params, advance)
    if preset is not None:
        result["preset"] = preset
    return result


def _print_totals(result: dict) -> None:
    console.print(
        f"passed {result['passed']}/{result['scenes']}; gap scenes ({result['gap_scenes']}): "
        f"DR {_fraction(result['dr'])}, AFN {_fraction(result['afn'])}, AFP {_fraction(result['afp'])}; "
        f"no gap right {result['none_correct']}/{result['none_scenes']}; "
        f"partial right {result['partial_correct']}/{result['partial_scenes']}", highlight=False)
    _print_provenance(result)


def bench_dataset(
    folder: Annotated[Path, typer.Argument(help="A folder of labelled scenes (scene.json each; optional "
                                                "index.json), or one scene folder.")],
    preset: PresetOption = None,
    workers: Annotated[int, typer.Option(help="Parallel worker processes.")] = 1,
    json_path: JsonOutOption = None,
) -> None:
    """Detection on labelled scenes from anywhere: per scene and DR, AFN, AFP, 'no gap' and 'partial' answers."""
    from gapflyt.bench.dataset import run_dataset_benchmark

    result = _run_on_scenes(folder, preset, workers, json_path, lambda params, advance: run_dataset_benchmark(
        folder, params, workers=workers, on_result=advance))
    _print_rows(result["rows"])
    _print_totals(result)
    if json_path:
        write_json(json_path, result)


def _print_invariance(result: dict) -> None:
    from gapflyt.bench.invariance import VARIANTS

    table = Table(title=f"Same frames in another form: IoU of the main gap with the original's "
                        f"(same gap at >= {result['min_iou']:g}; JPEG quality {result['jpeg_quality']})")
    table.add_column("scene")
    for name in VARIANTS:
        table.add_column(name, justify="right")
    for r in result["rows"]:
        cells = [_fraction(r["iou"].get(name)) for name in VARIANTS] if r["found"] else ["no gap"] + [""] * (
            len(VARIANTS) - 1)
        table.add_row(escape(r["name"]), *cells)
    console.print(table)
    parts = [f"{name} {v['same_gap']}/{v['compared']} (median {_fraction(v['median_iou'])}, lowest "
             f"{_fraction(v['min_iou'])})" for name, v in result["variants"].items()]
    console.print(f"same main gap, of {result['compared']} scenes with a gap: " + "; ".join(parts), highlight=False)
    _print_provenance(result)


def bench_invariance(
    folder: Annotated[Path, typer.Argument(help="A folder of labelled scenes (as for 'bench dataset'), or one "
                                                "scene folder.")],
    jpeg_quality: Annotated[int, typer.Option(help="Quality of the JPEG round trip, 1-100.")] = 90,
    preset: PresetOption = None,
    workers: Annotated[int, typer.Option(help="Parallel worker processes.")] = 1,
    json_path: JsonOutOption = None,
) -> None:
    """The same frames as BGR, gray, in reverse scan order and as JPEG: is the main gap the same (IoU >= 0.95)?"""
    from gapflyt.bench.invariance import run_invariance_benchmark

    check_count_option(jpeg_quality, "--jpeg-quality", 1, 100)
    result = _run_on_scenes(folder, preset, workers, json_path, lambda params, advance: run_invariance_benchmark(
        folder, params, jpeg_quality=jpeg_quality, workers=workers, on_result=advance))
    _print_invariance(result)
    if json_path:
        write_json(json_path, result)
