"""Flight commands of the ``gapflyt`` tool: ``gapflyt fly`` and ``gapflyt bench fly``.

Imported by :mod:`gapflyt.cli`, which owns the apps; this module only registers commands.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.table import Table

from gapflyt.cli.app import _fail, _write_json, app, bench_app, console, err_console
from gapflyt.errors import InvalidInputError

EXIT_MISSION_FAILED = 1


def _mission_config(speed: float, exposure_ms: float = 0.0, readout_ms: float = 0.0):
    from gapflyt.mission.mission import MissionConfig

    try:
        return MissionConfig(forward_speed_mps=speed, exposure_s=exposure_ms / 1e3, readout_s=readout_ms / 1e3)
    except InvalidInputError as exc:
        _fail(str(exc))


@app.command()
def fly(
    seed: Annotated[int, typer.Option(help="Seed of the random flight scene and the camera noise.")] = 0,
    speed: Annotated[float, typer.Option(help="Forward speed of the approach, m/s.")] = 2.5,
    shape: Annotated[Optional[str], typer.Option(help="Gap shape (default: drawn from all shapes).")] = None,
    out: Annotated[Path, typer.Option(help="Folder for onboard.mp4, trajectory.png and flight.json.")] = Path("gapflyt-fly"),
    exposure_ms: Annotated[float, typer.Option(help="Camera exposure, ms: motion blur (0: off; ~5x slower).")] = 0.0,
    readout_ms: Annotated[float, typer.Option(help="Rolling-shutter readout, ms (0: global shutter; ~16x slower).")] = 0.0,
) -> None:
    """Fly one GapFlyt mission (scan, detect, servo, traverse) in a seeded random scene.

    Exit status 0 when the vehicle passed through the gap, 1 for any other
    outcome (the reason is printed), 2 on bad input.
    """
    from gapflyt.bench.fly import FlightBenchConfig, flight_scene
    from gapflyt.sim.shapes import normalise_shape_name

    config = _mission_config(speed, exposure_ms, readout_ms)
    try:
        shapes = (normalise_shape_name(shape),) if shape else FlightBenchConfig().shapes
        flight = flight_scene(seed, FlightBenchConfig(mission=config, shapes=shapes))
    except InvalidInputError as exc:
        _fail(str(exc))
    result = fly_and_report(flight, config, seed, out)
    if not result.success:
        raise typer.Exit(EXIT_MISSION_FAILED)


def fly_and_report(flight, config, seed: int, out: Path):
    """Fly `flight`, print the outcome, write onboard.mp4, trajectory.png and flight.json to `out`.

    Returns the :class:`gapflyt.mission.MissionResult`. ``gapflyt demo`` can call this with
    ``gapflyt.sim.flight.default_flight_scene()`` and ``MissionConfig()``.
    """
    from gapflyt.mission.mission import fly_mission
    from gapflyt.viz.flight import plot_trajectory, write_onboard_video

    result = fly_mission(flight, config, seed=seed, record_frames=True)
    out.mkdir(parents=True, exist_ok=True)
    video = write_onboard_video(result, out / "onboard.mp4")
    figure = plot_trajectory(result, flight.scene, out / "trajectory.png")
    summary = {"seed": seed, "shape": flight.scene.shape, "tolerance_m": flight.tolerance_m, **result.summary()}
    _write_json(out / "flight.json", {**summary, "flight": flight.to_dict()})
    _print_flight(summary)
    console.print(f"wrote {video}, {figure} and {out / 'flight.json'}", highlight=False)
    return result


def _fmt(value, unit: str = "", digits: int = 3) -> str:
    if value is None:
        return "–"
    if isinstance(value, (list, tuple)):
        return " × ".join(f"{v:.{digits}f}" for v in value) + unit
    return f"{value:.{digits}f}{unit}"


def _print_flight(s: dict) -> None:
    table = Table(title=f"seed {s['seed']}: {s['shape']} gap, tolerance {s['tolerance_m'] * 100:.1f} cm")
    table.add_column("")
    table.add_column("")
    rows = [
        ("outcome", f"{s['status']}: {s['reason']}"),
        ("flight time", _fmt(s["time_s"], " s", 2)),
        ("path length", _fmt(s["path_length_m"], " m", 2)),
        ("min clearance", _fmt(None if s["min_clearance_m"] is None else s["min_clearance_m"] * 100, " cm", 1)),
        ("gap size est. (w × h)", _fmt(s["estimated_gap_size_m"], " m")),
        ("gap size true (w × h)", _fmt(s["true_gap_size_m"], " m")),
        ("wall depth est. / true", f"{_fmt(s['estimated_depth_m'], ' m')} / {_fmt(s['true_depth_m'], ' m')}"),
        ("detection IoU", _fmt(s["detection_iou"])),
        ("scans / re-detections", f"{s['scans']} / {s['redetections']}"),
        ("speed at the wall", _fmt(s["crossing_speed_mps"], " m/s", 2)),
        ("real-time factor", _fmt(s["realtime_factor"], "×", 2)),
    ]
    for k, v in rows:
        table.add_row(k, v)
    console.print(table)


@bench_app.command("fly")
def bench_fly(
    trials: Annotated[int, typer.Option(help="Number of seeded trials per speed.")] = 150,
    speed: Annotated[Optional[list[float]], typer.Option("--speed", help="Forward speed, m/s; repeat for a sweep.")] = None,
    workers: Annotated[int, typer.Option(help="Parallel worker processes.")] = 1,
    first_seed: Annotated[int, typer.Option(help="Seed of the first trial; trials use consecutive seeds.")] = 0,
    json_path: Annotated[Optional[Path], typer.Option("--json", help="Write the results as JSON.")] = None,
    exposure_ms: Annotated[float, typer.Option(help="Camera exposure, ms: motion blur (0: off).")] = 0.0,
    readout_ms: Annotated[float, typer.Option(help="Rolling-shutter readout, ms (0: global shutter).")] = 0.0,
) -> None:
    """Whole missions on seeded random scenes: success rate (95 % Wilson CI), failures by cause, real-time factor."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from gapflyt.bench.fly import FlightBenchConfig, run_flight_benchmark

    if trials < 1 or workers < 1:
        _fail("--trials and --workers must be at least 1")
    speeds = speed or [2.5]
    results = []
    for v in speeds:
        config = FlightBenchConfig(mission=_mission_config(v, exposure_ms, readout_ms))
        t0 = time.perf_counter()
        with Progress("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), console=err_console) as progress:
            task = progress.add_task(f"fly {v:g} m/s", total=trials)
            result = run_flight_benchmark(trials, first_seed, config, workers,
                                          on_result=lambda _r: progress.advance(task))
        result["wall_s"] = time.perf_counter() - t0
        results.append(result)
    _print_bench(results)
    m = results[0]["machine"]
    console.print(f"seeds {first_seed}..{first_seed + trials - 1}; {m['machine']}; {workers} worker(s); "
                  f"gapflyt {m['gapflyt']}; {m['date']}", highlight=False)
    if json_path:
        _write_json(json_path, results[0] if len(results) == 1 else {"sweep": results, "machine": m})


def _print_bench(results: list[dict]) -> None:
    table = Table(title="GapFlyt missions in simulation (Bebop 2 + TX2)")
    for col in ("v m/s", "n", "success", "95% CI", "5 cm", "failures", "s/trial", "RT× wall", "RT× cpu"):
        table.add_column(col, justify="left" if col == "failures" else "right")
    for r in results:
        lo, hi = r["ci95"]
        fails = ", ".join(f"{k} {n}" for k, n in sorted(r["failures"].items(), key=lambda kv: -kv[1])) or "–"
        table.add_row(f"{r['speed_mps']:g}", str(r["trials"]), f"{r['success_rate'] * 100:.1f} %",
                      f"{lo * 100:.1f}–{hi * 100:.1f} %", f"{r['tight']['successes']}/{r['tight']['trials']}",
                      fails, f"{r['seconds_per_trial']:.2f}", f"{r['realtime_factor']:.2f}",
                      f"{r['realtime_factor_cpu']:.2f}")
    console.print(table)
