"""The experiments of the report, run with the benchmarks' own trial functions.

Every number comes from :func:`gapflyt.bench.detect.run_detection_benchmark`,
:func:`gapflyt.bench.track.run_track_benchmark` or
:func:`gapflyt.bench.fly.run_flight_benchmark` with the seeds stated beside
it, so ``gapflyt bench ...`` with the same seeds and settings prints the same
DR, AFN, AFP and success rates (run times differ from run to run). The
pictures come from :func:`example_detection`, which renders and detects one
trial with the same functions as the benchmark's trials.
"""

from __future__ import annotations

import dataclasses
import functools
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gapflyt._shared.formatting import format_number
from gapflyt.bench.detect import (
    ORACLE_FLOW,
    DetectionBenchConfig,
    method_label,
    render_trial_scan,
    run_detection_benchmark,
    trial_detection_params,
)
from gapflyt.bench.executor import TrialsInterrupted, run_trials
from gapflyt.bench.tables import PAPER_TABLE_II
from gapflyt.errors import InvalidInputError
from gapflyt.report.config import TEXTURE_SCENARIOS, ReportConfig
from gapflyt.report.document import Figure, Note, Section, Table
from gapflyt.viz.figures import (
    detection_panels,
    image_grid,
    plot_success_rate,
    plot_sweep,
)

__all__ = [
    "Cell", "ReportRun", "REAL_SCENE_DIR", "describe_detection_config", "example_detection",
    "real_frames_detection", "run_experiments", "trial_counts_text",
]

#: Real Bebop 2 frames of the authors (see ../shared/data/gapflyt-real/README.md).
REAL_SCENE_DIR = Path("../shared/data/gapflyt-real/scene-b")
#: The paper's Table III: run time (ms) and theoretical maximum speed (m/s) per tracker.
PAPER_TABLE_III = {"gms": (40.0, 0.40), "fast": (8.3, 1.92), "sift": (5.0, 3.20), "klt": (2.0, 8.00)}
#: The paper's flight result: 85 % of 150 real flights, speeds up to 2.5 m/s.
PAPER_FLIGHT = (0.85, 2.5)
_COLUMNS = ("input", "Ξ", "detection (green G∩O, yellow G∩O′, red G′∩O)")


@dataclass
class Cell:
    """One detection benchmark of the report: a configuration and its seeds."""

    label: str
    config: DetectionBenchConfig
    trials: int
    first_seed: int
    result: dict | None = None
    example: dict | None = None

    @property
    def seeds_text(self) -> str:
        return f"seeds {self.first_seed}–{self.first_seed + self.trials - 1}"


@dataclass
class ReportRun:
    """Everything an experiment needs: settings, where figures go, provenance."""

    config: ReportConfig
    out_dir: Path
    workers: int
    machine: dict
    real_dir: Path = REAL_SCENE_DIR
    progress: Callable[[str], None] = lambda _msg: None
    errors: list = field(default_factory=list)
    #: The detection cells finished so far (label and result), for a partial results.json after Ctrl-C.
    completed: list = field(default_factory=list)

    def provenance(self, seeds: str, params: str) -> str:
        m = self.machine
        return f"{seeds}; {params}; gapflyt {m['gapflyt']}, OpenCV {m['opencv']}; {m['machine']}; {m['date']}"

    def figure_path(self, name: str) -> tuple[Path, str]:
        """(absolute path, path relative to the page) of figure `name`."""
        rel = f"figures/{name}.png"
        return self.out_dir / rel, rel


def describe_detection_config(config: DetectionBenchConfig, per_row_method: bool = False) -> str:
    """Compact parameter line of a detection configuration (defaults of TS²P named as such).

    With `per_row_method` the flow and refinement read "<row>" (a table whose rows set them).
    """
    refine = config.refine if isinstance(config.refine, str) else ("default" if config.refine else "none")
    zf, zb = config.z_foreground_range_m, config.z_background_range_m
    span = lambda r: f"{r[0]:g} m" if r[0] == r[1] else f"{r[0]:g}–{r[1]:g} m"  # noqa: E731
    parts = [
        f"flow {'<row>' if per_row_method else config.flow}", f"refine {'<row>' if per_row_method else refine}",
        f"{config.image_height}×{config.image_width}",
        f"N={config.n_frames}", f"step {config.step_m:g} m", f"hfov {config.hfov_deg:g}°",
        f"noise σ {config.noise_sigma:g}", f"Z_F {span(zf)}", f"Z_B {span(zb)}",
    ]
    if config.textures:
        parts.append(f"textures {config.textures[0]}/{config.textures[1]}")
    if config.relief_amplitude_m > 0:
        parts.append(f"relief {config.relief_amplitude_m:g} m / {config.relief_wavelength_m:g} m")
    defaults = dataclasses.asdict(type(config.detection)())
    changed = {k: v for k, v in dataclasses.asdict(config.detection).items()
               if defaults[k] != v and k not in ("flow", "refine")}
    parts.append("TS²P parameters " + (", ".join(f"{k}={v}" for k, v in changed.items()) if changed else "default"))
    return ", ".join(parts)


# --------------------------------------------------------------------------- trial functions


def example_detection(task: int, tasks: tuple) -> dict:
    """Render and detect ``tasks[task] = (config, seed)``; the arrays the pictures need.

    Same scan, flow and detection as :func:`gapflyt.bench.detect.detection_trial`.
    """
    from gapflyt.perception.detect import detect_gap
    from gapflyt.perception.metrics import score_detection

    config, seed = tasks[task]
    scene, frames, ref_index = render_trial_scan(seed, config)
    reference = frames[ref_index]
    others = [f.image for i, f in enumerate(frames) if i != ref_index]
    out = {"seed": seed, "image": reference.image, "gap_mask": reference.gap_mask, "xi": None}
    try:
        det = detect_gap(reference.image, others, trial_detection_params(scene, frames, ref_index, config))
    except InvalidInputError as exc:
        return {**out, "found": False, "reason": f"refused: {exc}", "coverage": 0.0}
    score = score_detection(reference.gap_mask, det.opening)
    return {**out, "xi": det.xi, "opening": det.opening, "contour": det.contour, "found": det.found,
            "reason": det.reason, "coverage": score.coverage}


def real_frames_detection(task: int, methods: tuple, scene_dir: str) -> dict:
    """TS²P on the real frames 13 → 15 with ``methods[task]`` ("flownet2-file": the authors' flow)."""
    from gapflyt._shared.imagefiles import read_image
    from gapflyt.flow.io import read_flo
    from gapflyt.perception.detect import DetectionParams, detect_gap
    from gapflyt.perception.given_flow import detect_gap_from_flows

    method = methods[task]
    folder = Path(scene_dir)
    reference, target = read_image(folder / "frame_0013.png"), read_image(folder / "frame_0015.png")
    out = {"method": method, "image": reference, "gap_mask": None, "xi": None}
    try:
        if method == "flownet2-file":
            flow = read_flo(folder / "flownet2_0013_to_0015.flo")
            det = detect_gap_from_flows(reference, [target], [flow], name="flownet2 (authors' .flo)")
        else:
            det = detect_gap(reference, [target], DetectionParams(flow=method, fallback_flow=None))
    except InvalidInputError as exc:
        return {**out, "found": False, "reason": f"refused: {exc}", "ms": float("nan")}
    return {**out, "xi": det.xi, "opening": det.opening, "contour": det.contour, "found": det.found,
            "reason": det.reason, "ms": det.timings_ms["total"], "area_px": det.area_px,
            "confidence": det.confidence}


# --------------------------------------------------------------------------- detection cells


def _run_cells(run: ReportRun, cells: list[Cell]) -> None:
    for cell in cells:
        run.progress(f"detection: {cell.label} ({cell.trials} trials)")
        try:
            cell.result = run_detection_benchmark(trials=cell.trials, first_seed=cell.first_seed,
                                                  config=cell.config, workers=run.workers)
        except TrialsInterrupted as exc:
            run.completed.append({"label": cell.label, **(exc.partial or {})})
            raise
        run.completed.append({"label": cell.label, **cell.result})


def _run_examples(run: ReportRun, cells: list[Cell]) -> None:
    """One picture trial per cell (its first seed), all in one batch of the executor."""
    tasks = tuple((c.config, c.first_seed) for c in cells)
    if not tasks:
        return
    run.progress(f"pictures: {len(tasks)} example detections")
    examples = run_trials(functools.partial(example_detection, tasks=tasks), list(range(len(tasks))),
                          workers=run.workers)
    for cell, example in zip(cells, examples):
        cell.example = example


def _result_row(cell: Cell) -> list[str]:
    r = cell.result
    return [cell.label, str(r["trials"]), f"{r['median_ms']:.0f}", format_number(r["dr"], 2),
            format_number(r["afn"]), format_number(r["afp"]), format_number(r["mean_iou"])]


_RESULT_COLUMNS = ["Setting", "Trials", "Median run time (ms)", "DR", "AFN", "AFP", "mean IoU"]


def _grid_figure(run: ReportRun, cells: list[Cell], name: str, caption: str) -> Figure:
    rows = [(f"{c.label}\nseed {c.example['seed']}, λ_D {c.example['coverage']:.2f}", detection_panels(c.example))
            for c in cells if c.example is not None]
    path, rel = run.figure_path(name)
    image_grid(rows, _COLUMNS, path)
    params = describe_detection_config(cells[0].config)
    return Figure(rel, caption, run.provenance(f"seed {cells[0].first_seed} of each row", params))


# --------------------------------------------------------------------------- Table II


def _table_ii_cells(config: ReportConfig) -> tuple[list[Cell], list[str]]:
    from gapflyt.flow.backends import available_methods

    backends = list(config.backends) if config.backends is not None else available_methods()
    cells, skipped = [], []
    for flow in [*backends, ORACLE_FLOW]:
        trials = config.table_trials if flow == ORACLE_FLOW else config.trials_for(flow)
        if trials < 1:
            skipped.append(flow)
            continue
        for refine in (True, False):
            cfg = config.base.with_method(flow, refine)
            cells.append(Cell(method_label(flow, refine), cfg, trials, config.first_seed))
    return cells, skipped


def _paper_row_for(flow: str):
    if flow.startswith("dis"):
        return next(r for r in PAPER_TABLE_II if r[0].startswith("TS²P DIS"))
    return None


def _table_ii_section(run: ReportRun, cells: list[Cell], skipped: list[str]) -> Section:
    section = Section("table-ii", "Detection methods (Table II analogue)")
    section.add(Note(
        "Each flow backend with and without boundary refinement, and the oracle: the same TS²P pipeline on the "
        "renderer's exact flow (upper bound of any flow estimator). Paper columns quote the paper's Table II "
        "(NVIDIA TX2; DIS rows beside the paper's TS²P DIS). Run times are medians of the detection alone "
        f"(rendering excluded), measured while {run.workers} worker process(es) ran trials in parallel; "
        "the oracle's time excludes its flow."
    ))
    rows = []
    for cell in cells:
        paper = _paper_row_for(cell.config.flow)
        beside = ["–"] * 4 if paper is None else [paper[1], *(format_number(v, 2) for v in paper[2:5])]
        rows.append(_result_row(cell) + beside)
    for name, ms, dr, afn, afp in PAPER_TABLE_II:
        rows.append([name, "150", "–", "–", "–", "–", "–", ms, *(format_number(v, 2) for v in (dr, afn, afp))])
    trials = sorted({c.trials for c in cells})
    section.add(Table(
        "Table II analogue: run time, DR, AFN, AFP (ours) beside the paper's",
        ["Method", "Trials", "Median run time (ms)", "DR", "AFN", "AFP", "mean IoU",
         "Paper run time (ms)", "Paper DR", "Paper AFN", "Paper AFP"],
        rows,
        run.provenance(f"seeds {run.config.first_seed}–{run.config.first_seed + max(trials) - 1} "
                       f"(each row its first {', '.join(map(str, trials))} as its Trials column says)",
                       describe_detection_config(run.config.base, per_row_method=True)),
    ))
    if skipped:
        section.add(Note(f"Left out of this run (0 trials configured, seconds per flow): {', '.join(skipped)}."))
    refined = [c for c in cells if c.config.refine]
    if refined:
        section.add(_grid_figure(run, refined, "table2_examples", "First trial of each method (with refinement)"))
    return section


# --------------------------------------------------------------------------- sweeps


@dataclass
class Sweep:
    """A one-parameter sweep like the paper's Figs. 7, 9 and 10."""

    anchor: str
    title: str
    xlabel: str
    note: str
    values: list
    cells: list[Cell]


def _sweeps(config: ReportConfig) -> list[Sweep]:
    base, n, s0 = config.base, config.sweep_trials, config.first_seed
    replace = dataclasses.replace
    zb = config.z_background_sweep_m
    return [
        Sweep("sweep-n", "Ξ and DR against N (Fig. 10)", "N (scan frames besides the reference)",
              "More scan frames average the flow noise out of Ξ (√N).", list(config.n_values),
              [Cell(f"N={v}", replace(base, n_frames=v), n, s0) for v in config.n_values]),
        Sweep("sweep-zf", f"Ξ and DR against Z_F with Z_B = {zb:g} m (Fig. 7)", "Z_F (m)",
              "As Z_F approaches Z_B the parallax contrast, and with it the fidelity of Ξ, drops.",
              list(config.z_foreground_values_m),
              [Cell(f"Z_F={v:g} m", replace(base, z_foreground_range_m=(v, v), z_background_range_m=(zb, zb)), n, s0)
               for v in config.z_foreground_values_m]),
        Sweep("sweep-size", "Ξ and DR against image size (Fig. 9)", "image size (H×W)",
              "Every pixel size of TS²P is a share of the image diagonal; scenes are the same at every size.",
              [f"{h}×{w}" for h, w in config.image_sizes],
              [Cell(f"{h}×{w}", replace(base, image_height=h, image_width=w), n, s0) for h, w in config.image_sizes]),
        Sweep("sweep-baseline", "Ξ and DR against the scan baseline", "step between scan poses (m)",
              "A very small baseline effectively lowers N; a large one makes the flow harder.",
              list(config.scan_steps_m),
              [Cell(f"step {v:g} m", replace(base, step_m=v), n, s0) for v in config.scan_steps_m]),
    ]


def _scenario_sweep(config: ReportConfig) -> Sweep:
    cells = []
    for sc in TEXTURE_SCENARIOS:
        if sc.number not in config.scenarios:
            continue
        cfg = dataclasses.replace(config.base, textures=sc.textures, relief_amplitude_m=sc.relief_amplitude_m,
                                  z_foreground_range_m=(2.8, 2.8), z_background_range_m=(5.6, 5.6), n_frames=3)
        # Scenarios 8–10 have the same textures: separate seed blocks give them different gaps.
        first = config.first_seed + 1000 * sc.number
        cells.append(Cell(f"{sc.number}: {sc.foreground} / {sc.background}", cfg, config.scenario_trials, first))
    return Sweep("textures", "Texture scenarios (paper appendix)", "scenario",
                 "The ten foreground/background setups of the paper's appendix (Z_F = 2.8 m, Z_B = 5.6 m, N = 3), "
                 "made from bundled photos and procedural textures. Stand-ins: Bumpy = newspaper with a smooth depth "
                 "relief of up to 8 cm (the paper's crumpled paper protruded about 25 % of the distance), Leaves = "
                 "the grass photo with 3 cm relief, Door and Low-Texture = the low-texture wall, Wall = the 'text' "
                 "photo, Cloth = band-limited noise, Newspaper = procedural newsprint ('page' photo when both walls "
                 "would be newsprint).",
                 [c.label.split(":")[0] for c in cells], cells)


def _sweep_section(run: ReportRun, sweep: Sweep) -> Section:
    section = Section(sweep.anchor, sweep.title)
    section.add(Note(sweep.note))
    cells = sweep.cells
    varying = ", ".join(c.label for c in cells)
    prov = run.provenance(", ".join(f"{c.label}: {c.seeds_text}" for c in cells) if len({c.first_seed for c in cells}) > 1
                          else cells[0].seeds_text, f"rows vary {varying}; otherwise "
                          + describe_detection_config(cells[0].config))
    section.add(Table(sweep.title, _RESULT_COLUMNS, [_result_row(c) for c in cells], prov))
    path, rel = run.figure_path(f"{sweep.anchor}_metrics")
    plot_sweep(sweep.values, [c.result for c in cells], sweep.xlabel, sweep.title, path)
    section.add(Figure(rel, f"DR, AFN, AFP and mean IoU against {sweep.xlabel}", prov))
    section.add(_grid_figure(run, cells, f"{sweep.anchor}_examples", f"Input, Ξ and detection per {sweep.xlabel}"))
    return section


# --------------------------------------------------------------------------- tracking and flight


def _unavailable(section: Section, what: str, exc: BaseException, run: ReportRun) -> Section:
    """Say plainly that a benchmark could not give numbers (missing module, or it failed)."""
    state = "is not available in this build" if isinstance(exc, ImportError) else "failed in this run"
    text = f"{what} {state} ({type(exc).__name__}: {exc})."
    run.errors.append({"section": section.anchor, "error": text, "traceback": traceback.format_exc()})
    section.add(Note(text + " No numbers are shown."))
    return section


def _run_guarded(section: Section, what: str, run: ReportRun, count: int, compute: Callable):
    """``compute()``, or None after noting on `section` why there are no numbers.

    `count` is the configured number of trials (0 leaves the benchmark out).
    A benchmark missing from this build, or failing, must not take the rest
    of the report down; the page and ``results.json`` say what happened.
    """
    if count < 1:
        section.add(Note(f"{what} left out of this run (0 trials configured)."))
        return None
    try:
        return compute()
    except Exception as exc:
        _unavailable(section, what, exc, run)
        return None


def _track_section(run: ReportRun) -> tuple[Section, dict | None]:
    section = Section("table-iii", "Tracking methods (Table III analogue)")
    cfg = run.config

    def compute():
        from gapflyt.bench.track import TrackBenchConfig, run_track_benchmark

        track_config = TrackBenchConfig(scan=cfg.base, n_frames=cfg.track_frames)
        run.progress(f"tracking: {cfg.track_sequences} sequences of {cfg.track_frames} frames")
        return track_config, run_track_benchmark(sequences=cfg.track_sequences, first_seed=cfg.first_seed,
                                                 config=track_config, workers=run.workers)

    outcome = _run_guarded(section, "The tracking benchmark (gapflyt bench track)", run, cfg.track_sequences, compute)
    if outcome is None:
        return section, None
    track_config, result = outcome
    rows = []
    for r in result["rows"]:
        paper = PAPER_TABLE_III.get(r["method"])
        rows.append([r["label"], str(r["sequences"]), format_number(r["median_ms"], 2),
                     format_number(r["vmax_mps"], 2), format_number(r["err_median_px"], 1),
                     format_number(r["err_p95_px"], 1), str(r["track_losses"]),
                     "–" if paper is None else f"{paper[0]:g}", "–" if paper is None else f"{paper[1]:.2f}"])
    prov = run.provenance(
        f"seeds {cfg.first_seed}–{cfg.first_seed + cfg.track_sequences - 1} (detection failures: "
        f"{result['detection_failures'] or 'none'})",
        f"{cfg.track_frames} frames at {track_config.fps:g} Hz; v_max: {result['vmax_formula']} with "
        f"Z_F {result['vmax_parameters']['z_foreground_m']} m, Z_B {result['vmax_parameters']['z_background_m']} m, "
        f"f {result['vmax_parameters']['focal_px']:.1f} px; scan: {describe_detection_config(cfg.base)}")
    section.add(Table("Table III analogue: run time per frame and theoretical maximum speed",
                      ["Method", "Sequences", "Median ms/frame", "Theo. max. speed (m/s)", "Median error (px)",
                       "p95 error (px)", "Track losses", "Paper ms", "Paper speed (m/s)"], rows, prov))
    return section, result


def _flight_section(run: ReportRun) -> tuple[Section, list | None]:
    section = Section("flight", "Flight success rate against speed")
    cfg = run.config

    def compute():
        from gapflyt.bench.fly import FlightBenchConfig, run_flight_benchmark
        from gapflyt.mission.config import MissionConfig

        results = []
        for speed in cfg.flight_speeds_mps:
            run.progress(f"flight: {cfg.flight_trials} trials at {speed:g} m/s")
            fly_config = FlightBenchConfig(mission=MissionConfig(forward_speed_mps=speed))
            results.append(run_flight_benchmark(trials=cfg.flight_trials, first_seed=cfg.first_seed,
                                                config=fly_config, workers=run.workers))
        return results

    results = _run_guarded(section, "The flight benchmark (gapflyt bench fly)", run, cfg.flight_trials, compute)
    if results is None:
        return section, None
    rows = [[f"{r['speed_mps']:g}", str(r["trials"]), f"{r['success_rate'] * 100:.0f} %",
             f"{r['ci95'][0] * 100:.0f}–{r['ci95'][1] * 100:.0f} %",
             ", ".join(f"{k} {v}" for k, v in sorted(r["failures"].items())) or "none"] for r in results]
    prov = run.provenance(f"seeds {cfg.first_seed}–{cfg.first_seed + cfg.flight_trials - 1} at every speed",
                          "FlightBenchConfig defaults but the forward speed (see results.json for all settings)")
    section.add(Note(f"The paper reports {PAPER_FLIGHT[0] * 100:.0f} % success over 150 real flights at speeds up to "
                     f"{PAPER_FLIGHT[1]:g} m/s."))
    section.add(Table("Flight success rate (95 % Wilson interval)", ["Speed (m/s)", "Trials", "Success", "95 % CI",
                                                                     "Failures"], rows, prov))
    path, rel = run.figure_path("flight_success")
    plot_success_rate([r["speed_mps"] for r in results], [r["success_rate"] for r in results],
                      [r["ci95"] for r in results], path, *PAPER_FLIGHT)
    section.add(Figure(rel, "Success rate against forward speed", prov))
    return section, results


# --------------------------------------------------------------------------- real frames


def _real_section(run: ReportRun, backends: list[str]) -> tuple[Section, list | None]:
    section = Section("real", "Real frames (authors' Bebop 2, scene b)")
    folder = run.real_dir
    needed = ["frame_0013.png", "frame_0015.png", "flownet2_0013_to_0015.flo"]
    missing = [n for n in needed if not (folder / n).is_file()]
    if missing:
        section.add(Note(f"Skipped: the real frames are not present ({folder} lacks {', '.join(missing)})."))
        return section, None
    methods = (*backends, "flownet2-file")
    run.progress(f"real frames: {len(methods)} flows")
    results = run_trials(functools.partial(real_frames_detection, methods=methods, scene_dir=str(folder)),
                         list(range(len(methods))), workers=run.workers)
    section.add(Note("TS²P on frame 13 with frame 15 as the one scan frame (N = 1), for each backend and for the "
                     "authors' own FlowNet2 flow file (flownet2_0013_to_0015.flo, read with gapflyt.flow.read_flo, "
                     "fed to the same pipeline). There is no ground truth for these frames: the overlay shows O."))
    rows = [[r["method"], "yes" if r["found"] else "no", str(r.get("area_px", "–")),
             format_number(r.get("confidence"), 2), format_number(r["ms"], 0), r["reason"] or ""] for r in results]
    prov = run.provenance(f"frames {folder}/frame_0013.png → frame_0015.png (no seed)",
                          "TS²P parameters default, refinement default")
    section.add(Table("Detection on the real frames", ["Flow", "Found", "Area (px)", "Confidence", "Run time (ms)",
                                                       "Reason"], rows, prov))
    path, rel = run.figure_path("real_frames")
    image_grid([(r["method"], detection_panels(r)) for r in results], ("frame 13", "Ξ", "detection O"), path)
    section.add(Figure(rel, "Ξ and detection per flow; last row: the authors' FlowNet2 flow", prov))
    return section, results


# --------------------------------------------------------------------------- all of it


def run_experiments(run: ReportRun) -> tuple[list[Section], dict]:
    """Run every experiment of `run.config`; the sections and the raw results (JSON-ready).

    Detection cells run first, then one batch of example pictures, then
    tracking, flight and the real frames.
    """
    cfg = run.config
    table_cells, skipped = _table_ii_cells(cfg)
    sweeps = [*_sweeps(cfg), _scenario_sweep(cfg)]
    all_cells = table_cells + [c for s in sweeps for c in s.cells]
    t0 = time.perf_counter()
    _run_cells(run, all_cells)
    _run_examples(run, [c for c in table_cells if c.config.refine] + [c for s in sweeps for c in s.cells])
    detection_s = time.perf_counter() - t0

    sections = [_table_ii_section(run, table_cells, skipped)]
    track_section, track_result = _track_section(run)
    flight_section, flight_results = _flight_section(run)
    sections += [track_section, flight_section]
    sections += [_sweep_section(run, s) for s in sweeps]
    real_backends = list(cfg.real_backends) if cfg.real_backends is not None else list(
        dict.fromkeys(c.config.flow for c in table_cells if c.config.flow != ORACLE_FLOW))
    real_section, real_results = _real_section(run, real_backends)
    sections.append(real_section)

    def strip(cell: Cell) -> dict:
        return {"label": cell.label, **cell.result}

    raw = {
        "table_ii": [strip(c) for c in table_cells],
        "table_ii_skipped": skipped,
        "sweeps": {s.anchor: [strip(c) for c in s.cells] for s in sweeps},
        "track": track_result,
        "flight": flight_results,
        "real": None if real_results is None else [
            {k: v for k, v in r.items() if not isinstance(v, np.ndarray)} for r in real_results],
        "detection_wall_s": detection_s,
        "errors": run.errors,
    }
    return sections, raw


def trial_counts_text(cfg: ReportConfig) -> str:
    """The trial counts of a run, as stated on the page."""
    slow = ", ".join(f"{k} {v}" for k, v in sorted(cfg.backend_trials.items()))
    return (f"Table II: {cfg.table_trials} trials per cell" + (f" ({slow})" if slow else "")
            + f"; sweeps: {cfg.sweep_trials} per cell; texture scenarios: {cfg.scenario_trials} per scenario; "
            f"tracking: {cfg.track_sequences} sequences of {cfg.track_frames} frames; flight: {cfg.flight_trials} "
            f"trials per speed at {', '.join(f'{v:g}' for v in cfg.flight_speeds_mps)} m/s")

