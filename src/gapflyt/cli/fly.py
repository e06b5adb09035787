"""Flight commands of the ``gapflyt`` tool: ``gapflyt fly`` and ``gapflyt bench fly``."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.table import Table

from gapflyt._shared.formatting import MISSING, format_number
from gapflyt._shared.jsonio import write_json
from gapflyt.cli._common import (
    EXIT_MISSION_FAILED,
    JsonOutOption,
    console,
    exit_status_on_error,
    fail,
    output_folder,
    progress_bar,
)

__all__ = ["fly", "bench_fly", "fly_and_report"]


def _mission_config(speed: float, exposure_ms: float = 0.0, readout_ms: float = 0.0):
    from gapflyt.mission.config import MissionConfig

    with exit_status_on_error():
        return MissionConfig(forward_speed_mps=speed, exposure_s=exposure_ms / 1e3, readout_s=readout_ms / 1e3)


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
    with exit_status_on_error():
        shapes = (normalise_shape_name(shape),) if shape else FlightBenchConfig().shapes
        flight = flight_scene(seed, FlightBenchConfig(mission=config, shapes=shapes))
    result = fly_and_report(flight, config, seed, out)
    if not result.success:
        raise typer.Exit(EXIT_MISSION_FAILED)


def fly_and_report(flight, config, seed: int, out: Path):
    """Fly `flight`, print the outcome, write onboard.mp4, trajectory.png and flight.json to `out`.

    Returns the :class:`gapflyt.sim.harness.MissionResult`. ``gapflyt demo`` can call this with
    ``gapflyt.sim.flight.default_flight_scene()`` and ``MissionConfig()``.
    """
    from gapflyt.sim.harness import fly_mission
    from gapflyt.viz.flight import plot_trajectory, write_onboard_video

    result = fly_mission(flight, config, seed=seed, record_frames=True)
    output_folder(out)
    video = write_onboard_video(result, out / "onboard.mp4")
    figure = plot_trajectory(result, flight.scene, out / "trajectory.png")
    summary = {"seed": seed, "shape": flight.scene.shape, "tolerance_m": flight.tolerance_m, **result.summary()}
    write_json(out / "flight.json", {**summary, "flight": flight.to_dict()})
    _print_flight(summary)
    console.print(escape(f"wrote {video}, {figure} and {out / 'flight.json'}"), highlight=False)
    return result


def _print_flight(s: dict) -> None:
    table = Table(title=escape(f"seed {s['seed']}: {s['shape']} gap, tolerance {s['tolerance_m'] * 100:.1f} cm"))
    table.add_column("")
    table.add_column("")
    rows = [
        ("outcome", f"{s['status']}: {s['reason']}"),
        ("flight time", format_number(s["time_s"], 2, " s")),
        ("path length", format_number(s["path_length_m"], 2, " m")),
        ("min clearance", format_number(None if s["min_clearance_m"] is None else s["min_clearance_m"] * 100,
                                        1, " cm")),
        ("gap size est. (w × h)", format_number(s["estimated_gap_size_m"], 3, " m")),
        ("gap size true (w × h)", format_number(s["true_gap_size_m"], 3, " m")),
        ("wall depth est. / true",
         f"{format_number(s['estimated_depth_m'], 3, ' m')} / {format_number(s['true_depth_m'], 3, ' m')}"),
        ("detection IoU", format_number(s["detection_iou"])),
        ("scans / re-detections", f"{s['scans']} / {s['redetections']}"),
        ("speed at the wall", format_number(s["crossing_speed_mps"], 2, " m/s")),
        ("real-time factor", format_number(s["realtime_factor"], 2, "×")),
    ]
    for k, v in rows:
        table.add_row(k, escape(v))
    console.print(table)


def bench_fly(
    trials: Annotated[int, typer.Option(help="Number of seeded trials per speed.")] = 150,
    speed: Annotated[Optional[list[float]], typer.Option("--speed", help="Forward speed, m/s; repeat for a sweep.")] = None,
    workers: Annotated[int, typer.Option(help="Parallel worker processes.")] = 1,
    first_seed: Annotated[int, typer.Option(help="Seed of the first trial; trials use consecutive seeds.")] = 0,
    json_path: JsonOutOption = None,
    exposure_ms: Annotated[float, typer.Option(help="Camera exposure, ms: motion blur (0: off).")] = 0.0,
    readout_ms: Annotated[float, typer.Option(help="Rolling-shutter readout, ms (0: global shutter).")] = 0.0,
) -> None:
    """Whole missions on seeded random scenes: success rate (95 % Wilson CI), failures by cause, real-time factor."""
    from gapflyt.bench.fly import FlightBenchConfig, run_flight_benchmark

    if trials < 1 or workers < 1:
        fail("--trials and --workers must be at least 1")
    speeds = speed or [2.5]
    results = []
    for v in speeds:
        config = FlightBenchConfig(mission=_mission_config(v, exposure_ms, readout_ms))
        t0 = time.perf_counter()
        with progress_bar(f"fly {v:g} m/s", trials) as advance:
            result = run_flight_benchmark(trials, first_seed, config, workers, on_result=advance)
        result["wall_s"] = time.perf_counter() - t0
        results.append(result)
    _print_bench(results)
    m = results[0]["machine"]
    console.print(escape(f"seeds {first_seed}..{first_seed + trials - 1}; {m['machine']}; {workers} worker(s); "
                         f"gapflyt {m['gapflyt']}; {m['date']}"), highlight=False)
    if json_path:
        write_json(json_path, results[0] if len(results) == 1 else {"sweep": results, "machine": m})


def _print_bench(results: list[dict]) -> None:
    table = Table(title="GapFlyt missions in simulation (Bebop 2 + TX2)")
    for col in ("v m/s", "n", "success", "95% CI", "5 cm", "failures", "s/trial", "RT× wall", "RT× cpu"):
        table.add_column(col, justify="left" if col == "failures" else "right")
    for r in results:
        lo, hi = r["ci95"]
        fails = ", ".join(f"{k} {n}" for k, n in sorted(r["failures"].items(), key=lambda kv: -kv[1])) or MISSING
        table.add_row(f"{r['speed_mps']:g}", str(r["trials"]), f"{r['success_rate'] * 100:.1f} %",
                      f"{lo * 100:.1f}–{hi * 100:.1f} %", f"{r['tight']['successes']}/{r['tight']['trials']}",
                      escape(fails), f"{r['seconds_per_trial']:.2f}", f"{r['realtime_factor']:.2f}",
                      f"{r['realtime_factor_cpu']:.2f}")
    console.print(table)
