"""``gapflyt track`` and ``gapflyt bench track``: tracking on rendered approach sequences.

Imported by :mod:`gapflyt.cli`, which it extends: the commands register
themselves on its ``app`` and ``bench_app``.
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.table import Table

from gapflyt.cli.app import (
    EXIT_NO_GAP,
    _fail,
    _write_json,
    app,
    bench_app,
    console,
    err_console,
)
from gapflyt.errors import GapflytError, InvalidInputError, NoGapFoundError


def _check_methods(methods: list[str]) -> list[str]:
    from gapflyt.bench.track import TRACK_METHODS

    for m in methods:
        if m not in TRACK_METHODS:
            _fail(f"unknown tracking method {m!r}; valid: {', '.join(TRACK_METHODS)}")
    return methods


def _config(frames: int, width: int, height: int):
    from gapflyt.bench.detect import DetectionBenchConfig
    from gapflyt.bench.track import TrackBenchConfig

    if frames < 2:
        _fail(f"--frames must be at least 2 (the reference and one more), got {frames}")
    if width < 32 or height < 32:
        _fail(f"--width and --height must be at least 32 px, got {width}x{height}")
    return TrackBenchConfig(scan=DetectionBenchConfig(image_width=width, image_height=height), n_frames=frames)


@app.command()
def track(
    seed: Annotated[int, typer.Option(help="Seed of the random scene and approach.")] = 0,
    out: Annotated[Path, typer.Option(help="Output folder for track.csv and track.mp4.")] = Path("gapflyt-track"),
    frames: Annotated[int, typer.Option(help="Frames of the approach, the reference included.")] = 60,
    method: Annotated[str, typer.Option(help="Tracker: klt (ours), fast, orb, sift or gms.")] = "klt",
    video: Annotated[bool, typer.Option(help="Write the overlay video.")] = True,
    width: Annotated[int, typer.Option(help="Image width, px.")] = 576,
    height: Annotated[int, typer.Option(help="Image height, px.")] = 384,
) -> None:
    """Scan and detect a seeded random gap, then track it while approaching.

    Writes OUT/track.csv (one row per frame) and OUT/track.mp4 (F blue, B
    green, O yellow, corners, x_s as a square, the true x_s as a white cross)
    and prints the error summary. Exits 3 when detection finds no gap.
    """
    from gapflyt.bench.track import (
        FRAME_COLUMNS,
        make_tracker,
        render_track_sequence,
        run_tracker,
        summarize_track,
    )
    from gapflyt.viz.detection import overlay_tracking, save_mp4

    if seed < 0:
        _fail(f"--seed must be >= 0, got {seed}")
    _check_methods([method])
    config = _config(frames, width, height)
    t0 = time.perf_counter()
    try:
        seq = render_track_sequence(seed, config)
    except NoGapFoundError as exc:
        err_console.print(str(exc), highlight=False)
        raise typer.Exit(EXIT_NO_GAP)
    except InvalidInputError as exc:
        _fail(str(exc))
    try:
        tracker = make_tracker(method, seq.images[0], seq.detection.opening, seq.fps)
    except GapflytError as exc:
        _fail(f"cannot start tracking on the detected opening: {exc}")
    pictures = []

    def draw(k, step):
        if video:
            pictures.append(overlay_tracking(seq.images[k], step, seq.safe_points[k]))

    records = run_tracker(tracker, seq, on_step=draw)
    diag = math.hypot(*seq.shape)
    summary = summarize_track(records, config.loss_error_fraction * diag)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "track.csv"
    with csv_path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=FRAME_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        for r in records:
            writer.writerow({k: (f"{v:.3f}" if isinstance(v, float) else v) for k, v in r.items()})
    written = [str(csv_path)]
    if video:
        save_mp4(out / "track.mp4", pictures, fps=seq.fps)
        written.append(str(out / "track.mp4"))
    _write_json(out / "summary.json", {"seed": seed, "method": method, **summary,
                                       "speed_mps": seq.speed_mps, "z_foreground_m": seq.z_foreground_m,
                                       "z_background_m": seq.z_background_m})
    console.print(
        f"seed {seed}, {method}: {len(records)} frames at {seq.shape[1]}x{seq.shape[0]}, approach "
        f"{seq.speed_mps:.2f} m/s from Z_F {seq.z_foreground_m:.2f} m (Z_B {seq.z_background_m:.2f} m)",
        highlight=False,
    )
    console.print(
        f"safe-point error: median {summary['err_median_px']:.2f} px, p95 {summary['err_p95_px']:.2f} px, "
        f"max {summary['err_max_px']:.2f} px (detection {summary['err_detection_px']:.2f} px); "
        f"resets F {summary['resets_foreground']}, B {summary['resets_background']}; "
        f"track losses {summary['track_losses']} ({summary['lost_frames']} frames); "
        f"median step {summary['median_ms']:.2f} ms; total {time.perf_counter() - t0:.1f} s",
        highlight=False,
    )
    console.print(f"wrote {', '.join(written)}, {out / 'summary.json'}", highlight=False)


@bench_app.command("track")
def bench_track(
    sequences: Annotated[int, typer.Option(help="Number of seeded approach sequences.")] = 8,
    first_seed: Annotated[int, typer.Option(help="Seed of the first sequence; consecutive seeds follow.")] = 0,
    frames: Annotated[int, typer.Option(help="Frames per approach, the reference included.")] = 60,
    methods: Annotated[Optional[list[str]], typer.Option("--method", help="Method to run (repeat); all by default.")] = None,
    workers: Annotated[int, typer.Option(help="Parallel worker processes (timings are cleanest with 1).")] = 1,
    width: Annotated[int, typer.Option(help="Image width, px.")] = 576,
    height: Annotated[int, typer.Option(help="Image height, px.")] = 384,
    json_path: Annotated[Optional[Path], typer.Option("--json", help="Write the results as JSON.")] = None,
) -> None:
    """KLT with FOE propagation against FAST, ORB, SIFT and GMS matching (the paper's Table III)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from gapflyt.bench.track import TRACK_METHODS, VMAX_FORMULA, run_track_benchmark

    if sequences < 1:
        _fail(f"--sequences must be at least 1, got {sequences}")
    if workers < 1:
        _fail(f"--workers must be at least 1, got {workers}")
    if first_seed < 0:
        _fail(f"--first-seed must be >= 0, got {first_seed}")
    chosen = _check_methods(methods or list(TRACK_METHODS))
    config = _config(frames, width, height)
    t0 = time.perf_counter()
    with Progress("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=err_console) as progress:
        task = progress.add_task(f"track {width}x{height}", total=sequences)
        result = run_track_benchmark(sequences, first_seed, config, chosen, workers,
                                     on_result=lambda _r: progress.advance(task))
    result["wall_s"] = time.perf_counter() - t0
    n_ok = sequences - len(result["detection_failures"])
    table = Table(title=f"Tracking (Table III), {n_ok} sequences x {frames} frames, {height}x{width}")
    # Matching baselines share the tracker's robust (LMedS) expansion fit, the RANSAC of Table III.
    for col in ("Method", "ms/frame", "CPU ms", "err med px", "err p95 px", "losses", "lost fr.", "v_max m/s"):
        table.add_column(col, justify="left" if col == "Method" else "right")
    for r in result["rows"]:
        table.add_row(r["label"], f"{r['median_ms']:.2f}", f"{r['median_cpu_ms']:.2f}",
                      f"{r['err_median_px']:.2f}", f"{r['err_p95_px']:.2f}",
                      str(r["track_losses"]), str(r["lost_frames"]), f"{r['vmax_mps']:.2f}")
    console.print(table)
    vp = result["vmax_parameters"]
    console.print(
        f"{VMAX_FORMULA}, Z_F = {vp['z_foreground_m']} m, Z_B = {vp['z_background_m']} m, "
        f"f = {vp['focal_px']:.1f} px, t_frame = median run time; a loss is a run of frames the tracker "
        f"reports LOST or with error > {result['loss_threshold_px']:.1f} px",
        highlight=False,
    )
    if result["detection_failures"]:
        console.print(f"no gap detected (not tracked): seeds {result['detection_failures']}", highlight=False)
    m = result["machine"]
    console.print(
        f"seeds {first_seed}..{first_seed + sequences - 1}; {m['machine']}; gapflyt {m['gapflyt']}, "
        f"OpenCV {m['opencv']}; {m['date']}; {result['wall_s']:.0f} s",
        highlight=False,
    )
    if json_path:
        _write_json(json_path, result)
    if n_ok == 0:
        _fail("no sequence had a detected gap, nothing was tracked", EXIT_NO_GAP)
