"""Assemble the report: run the experiments, write the pages and the raw results."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from gapflyt._shared.jsonio import write_json
from gapflyt.bench.executor import check_executor, using_executor
from gapflyt.bench.record import machine_record
from gapflyt.errors import InvalidInputError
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
        For ``workers < 1``, an unknown executor or Ray missing.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidInputError(f"workers must be an integer >= 1, got {workers!r}")
    check_executor(executor)
    config = config or PRESETS["full"]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    machine = machine_record()
    run = ReportRun(config, out_dir, workers, machine, Path(real_dir), progress or (lambda _m: None))
    t0 = time.perf_counter()
    with using_executor(executor, workers):
        sections, raw = run_experiments(run)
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
    payload = {"config": config.describe(), "workers": workers, "executor": executor, "wall_s": wall,
               "machine": machine, "cpu_count": os.cpu_count(), **raw}
    write_json(results_path, payload, indent=1)
    return ReportOutput(html_path, md_path, results_path, wall, doc, run.errors)
