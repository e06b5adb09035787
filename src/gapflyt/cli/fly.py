"""Flight commands of the ``gapflyt`` tool: ``gapflyt fly`` and ``gapflyt bench fly``."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.table import Table

from gapflyt._shared.formatting import MISSING, format_number
from gapflyt._shared.jsonio import write_json
from gapflyt._shared.limits import MAX_TRIALS
from gapflyt.cli._common import (
    EXIT_MISSION_FAILED,
    JsonOutOption,
    ResumeOption,
    check_count_option,
    check_output_file_option,
    check_output_folder_option,
    check_seed_option,
    check_workers_option,
    console,
    exit_on_interrupt,
    exit_status_on_error,
    fail,
    output_folder,
    progress_bar,
    resumed_trials,
    write_outputs,
)
from gapflyt.cli._rerun_option import RerunOption, rerun_log

__all__ = ["fly", "bench_fly", "fly_and_report"]


def _mission_config(speed: float):
    """The MissionConfig of the options; a bad speed exits 2 naming ``--speed``."""
    from gapflyt.errors import InvalidInputError
    from gapflyt.mission.config import MissionConfig

    with exit_status_on_error():
        try:
            return MissionConfig(forward_speed_mps=speed)
        except InvalidInputError as exc:
            raise InvalidInputError(str(exc).replace("forward_speed_mps", "--speed (m/s)")) from exc


def _simulation_settings(exposure_ms: float = 0.0, readout_ms: float = 0.0):
    """The simulated camera of the options; bad values exit 2 with the option's name and unit."""
    from gapflyt._shared.validation import check_real
    from gapflyt.constants import CAMERA_FRAME_RATE_HZ
    from gapflyt.sim.settings import SimulationSettings

    # Exposure and readout both happen within one frame interval of the camera.
    frame_ms = 1e3 / CAMERA_FRAME_RATE_HZ
    with exit_status_on_error():
        check_real(exposure_ms, f"--exposure-ms (at most one frame, {frame_ms:.1f} ms)", 0.0, frame_ms)
        check_real(readout_ms, f"--readout-ms (at most one frame, {frame_ms:.1f} ms)", 0.0, frame_ms)
        return SimulationSettings(exposure_s=exposure_ms / 1e3, readout_s=readout_ms / 1e3)


def fly(
    seed: Annotated[int, typer.Option(help="Seed of the random flight scene and the camera noise.")] = 0,
    speed: Annotated[float, typer.Option(help="Forward speed of the approach, m/s.")] = 2.5,
    shape: Annotated[Optional[str], typer.Option(help="Gap shape (default: drawn from all shapes).")] = None,
    out: Annotated[Path, typer.Option(help="Folder for onboard.mp4, trajectory.png and flight.json.")] = Path("gapflyt-fly"),
    exposure_ms: Annotated[float, typer.Option(help="Camera exposure, ms: motion blur (0: off; ~5x slower).")] = 0.0,
    readout_ms: Annotated[float, typer.Option(help="Rolling-shutter readout, ms (0: global shutter; ~16x slower).")] = 0.0,
    vehicle: Annotated[Optional[str], typer.Option(help="Fly over a link: tello or mavlink (see gapflyt.cli.vehicle).")] = None,
    address: Annotated[Optional[str], typer.Option(help="The vehicle: a Tello's IP, or a MAVLink URL (udpin:0.0.0.0:14540); none: the loopback peer.")] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="With --vehicle: print the commands, send nothing.")] = False,
    geofence: Annotated[Optional[str], typer.Option(help="With --vehicle: xmin,ymin,zmin,xmax,ymax,zmax, odometry frame, m.")] = None,
    max_speed: Annotated[float, typer.Option(help="With --vehicle: speed limit of every command, m/s.")] = 3.0,
    latency_ms: Annotated[float, typer.Option(help="With --vehicle and no --address: loopback delay, ms.")] = 0.0,
    loss: Annotated[float, typer.Option(help="With --vehicle and no --address: loopback datagram loss.")] = 0.0,
    record: Annotated[Optional[Path], typer.Option(
        help="Write the flight as a ROS bag: FILE.mcap or FILE.db3 (ROS 2 bag folder) or FILE.bag (ROS 1); "
             "gapflyt replay reads it.", show_default=False)] = None,
    rerun: RerunOption = None,
) -> None:
    """Fly one GapFlyt mission (scan, detect, servo, traverse) in a seeded random scene.

    Exit status 0 when the vehicle passed through the gap, 1 for any other
    outcome (the reason is printed), 2 on bad input. With ``--vehicle`` the
    mission flies over a Tello or MAVLink link (``gapflyt.cli.vehicle``).
    """
    if vehicle is not None:
        from gapflyt.cli.vehicle import fly_vehicle

        if record is not None or rerun is not None:
            fail("--record and --rerun apply to simulated flights, not to --vehicle")

        return fly_vehicle(vehicle, address, dry_run, geofence, max_speed, speed, seed, latency_ms, loss, out)
    from gapflyt.bench.fly import FlightBenchConfig, flight_scene
    from gapflyt.sim.shapes import normalise_shape_name

    config = _mission_config(speed)
    simulation = _simulation_settings(exposure_ms, readout_ms)
    check_seed_option(seed)
    check_output_folder_option(out, "--out")
    with exit_status_on_error():
        shapes = (normalise_shape_name(shape),) if shape else FlightBenchConfig().shapes
        flight = flight_scene(seed, FlightBenchConfig(mission=config, shapes=shapes))
    result = fly_and_report(flight, config, seed, out, simulation=simulation, record=record, rerun=rerun)
    if not result.success:
        raise typer.Exit(EXIT_MISSION_FAILED)


def fly_and_report(flight, config, seed: int, out: Path, *, simulation=None, record: Path | None = None,
                   rerun: Path | None = None):
    """Fly `flight`, print the outcome, write onboard.mp4, trajectory.png, frames.csv and flight.json to `out`.

    With `record`, the flight is also written as a ROS bag (:mod:`gapflyt.sim.recording`);
    with `rerun`, logged to that ``.rrd`` (:mod:`gapflyt.viz.rerun`). Bad paths exit 2 before the flight.

    Returns the :class:`gapflyt.sim.harness.MissionResult`. ``gapflyt demo`` can call this with
    ``gapflyt.sim.flight.default_flight_scene()`` and ``MissionConfig()``.
    """
    from gapflyt.sim.flightlog import command_csv, frame_csv
    from gapflyt.sim.harness import fly_mission
    from gapflyt.viz.flight import plot_trajectory, write_onboard_video

    log = rerun_log(rerun, "gapflyt-fly")
    output_folder(out)
    with log if log is not None else contextlib.nullcontext():
        on_frame = None
        if log is not None:
            from gapflyt.viz.rerun import MissionFrameLog

            log.scene(flight.scene)
            on_frame = MissionFrameLog(log)
        with exit_status_on_error():
            result = fly_mission(flight, config, seed=seed, simulation=simulation, record_frames=True, record=record,
                                 on_frame=on_frame)
        if log is not None:
            log.trajectory(result.times_s, result.positions)
            log.commands(result.commands)
    write_outputs([(out / "frames.csv", lambda: frame_csv(result.frame_outputs).encode()),
                   (out / "commands.csv", lambda: command_csv(result.commands).encode())])
    video = write_onboard_video(result, out / "onboard.mp4")
    figure = plot_trajectory(result, flight.scene, out / "trajectory.png")
    summary = {"seed": seed, "shape": flight.scene.shape, "tolerance_m": flight.tolerance_m, **result.summary()}
    write_json(out / "flight.json", {**summary, "flight": flight.to_dict()})
    _print_flight(summary)
    extras = [str(p) for p in (record, rerun) if p is not None]
    console.print(escape(f"wrote {video}, {figure}, {out / 'frames.csv'} and {out / 'flight.json'}"
                         + "".join(f", {p}" for p in extras)), highlight=False)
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
    resume: ResumeOption = None,
) -> None:
    """Whole missions on seeded random scenes: success rate (95 % Wilson CI), failures by cause, real-time factor."""
    from gapflyt.bench.fly import FlightBenchConfig, run_flight_benchmark

    # Every option and every speed of the sweep before the first trial.
    check_count_option(trials, "--trials", 1, MAX_TRIALS)
    check_seed_option(first_seed, "--first-seed", trials)
    check_workers_option(workers)
    check_output_file_option(json_path, "--json")
    simulation = _simulation_settings(exposure_ms, readout_ms)
    configs = [FlightBenchConfig(mission=_mission_config(v), simulation=simulation) for v in speed or [2.5]]
    from gapflyt.bench.executor import seed_list

    seeds = seed_list(first_seed, trials)
    finished = [resumed_trials(resume, seeds, c.describe(), speed_mps=c.mission.forward_speed_mps) for c in configs]
    results = []

    def sweep_so_far(partial: dict) -> dict:
        done = [*results, partial]
        return done[0] if len(done) == 1 else {"sweep": done, "partial": True, "machine": partial["machine"]}

    with exit_on_interrupt(json_path, sweep_so_far):
        for config, done in zip(configs, finished):
            with progress_bar(f"fly {config.mission.forward_speed_mps:g} m/s", trials) as advance:
                results.append(run_flight_benchmark(trials, first_seed, config, workers, on_result=advance,
                                                    done=done))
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
                      escape(fails), format_number(r["seconds_per_trial"], 2), format_number(r["realtime_factor"], 2),
                      format_number(r["realtime_factor_cpu"], 2))
    console.print(table)
