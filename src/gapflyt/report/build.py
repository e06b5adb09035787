"""Assemble the report: run the experiments, write the pages and the raw results."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from gapflyt._shared.jsonio import write_json
from gapflyt._shared.limits import check_workers
from gapflyt._shared.outputs import check_output_folder
from gapflyt._shared.validation import check_instance
from gapflyt.bench.executor import check_executor, using_executor
from gapflyt.bench.record import machine_record
from gapflyt.report.config import PRESETS, ReportConfig
from gapflyt.report.document import Document
from gapflyt.report.experiments import (
    REAL_SCENE_DIR,
    ReportRun,
    run_experiments,
    trial_counts_text,
)
from gapflyt.report.writers import write_document

__all__ = ["ReportOutput", "build_report"]


@dataclass
class ReportOutput:
    """Where the report went and how long it took."""

    html: Path
    markdown: Path
    results: Path
    wall_s: float
    document: Document
    errors: list


def build_report(
    out_dir,
    config: ReportConfig | None = None,
    workers: int = 2,
    executor: str = "local",
    real_dir=REAL_SCENE_DIR,
    progress: Callable[[str], None] | None = None,
) -> ReportOutput:
    """Run the experiment suite and write the report into `out_dir`.

    Parameters
    ----------
    out_dir : path
        Gets ``report.html``, ``report.md``, ``results.json`` (every number,
        seed and setting, and the per-trial records) and ``figures/``.
    config : ReportConfig, optional
        Default ``PRESETS["full"]``; ``PRESETS["quick"]`` is ``--quick``.
    workers : int
        Parallel trials (local processes, or the CPUs of a local Ray).
    executor : {"local", "ray"}
    real_dir : path
        Folder of the real frames; the section is skipped with a note when absent.
    progress : callable, optional
        Called with a short message as each stage starts.

    Returns
    -------
    ReportOutput

    Raises
    ------
    InvalidInputError
        For `workers` outside 1..4 × the CPUs, a `config` that is not a
        ReportConfig, an `out_dir` that cannot be a folder, an unknown
        executor or Ray missing; before any experiment runs.
    KeyboardInterrupt
        On Ctrl-C, after the workers have stopped and ``results.json`` holds
        the detection cells finished so far, marked ``"partial": true``.
    """
    check_workers(workers)
    check_executor(executor)
    config = check_instance(PRESETS["full"] if config is None else config, "config", ReportConfig)
    out_dir = check_output_folder(out_dir, "report folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    machine = machine_record()
    run = ReportRun(config, out_dir, workers, machine, Path(real_dir), progress or (lambda _m: None))
    t0 = time.perf_counter()
    try:
        with using_executor(executor, workers):
            sections, raw = run_experiments(run)
    except KeyboardInterrupt:
        write_json(out_dir / "results.json", {
            "partial": True, "config": config.describe(), "workers": workers, "executor": executor,
            "wall_s": time.perf_counter() - t0, "machine": machine, "completed_cells": run.completed,
            "errors": run.errors})
        run.progress(f"interrupted: the {len(run.completed)} finished detection cells are in "
                     f"{out_dir / 'results.json'}")
        raise
    wall = time.perf_counter() - t0
    doc = Document(
        title=f"gapflyt against GapFlyt (Sanket et al., RA-L 2018): {config.name} report",
        header=[
            f"Run '{config.name}': {trial_counts_text(config)}. Every cell uses consecutive seeds from "
            f"{config.first_seed} (texture scenario k from {config.first_seed} + 1000 k).",
            f"Total run time {wall / 60:.1f} min ({wall:.0f} s) with {workers} worker(s) on the '{executor}' "
            f"executor; gapflyt {machine['gapflyt']}, Python {machine['python']}, NumPy {machine['numpy']}, "
            f"OpenCV {machine['opencv']}; {machine['machine']}; {machine['date']}.",
            "The numbers equal those of `gapflyt bench detect|track|fly` run with the same seeds and settings "
            "(run times aside); results.json beside this page holds every setting and per-trial record.",
        ],
        sections=sections,
    )
    html_path, md_path = write_document(doc, out_dir)
    results_path = out_dir / "results.json"
    payload = {"partial": False, "config": config.describe(), "workers": workers, "executor": executor, "wall_s": wall,
               "machine": machine, "cpu_count": os.cpu_count(), **raw}
    write_json(results_path, payload, indent=1)
    return ReportOutput(html_path, md_path, results_path, wall, doc, run.errors)
