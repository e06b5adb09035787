"""``gapflyt track`` and ``gapflyt bench track``: tracking on rendered approach sequences."""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.table import Table

from gapflyt._shared.jsonio import write_json
from gapflyt.cli._common import (
    EXIT_NO_GAP,
    ImageHeightOption,
    ImageWidthOption,
    JsonOutOption,
    console,
    exit_status_on_error,
    fail,
    output_folder,
    progress_bar,
)
from gapflyt.constants import IMAGE_HEIGHT_PX, IMAGE_WIDTH_PX

__all__ = ["track", "bench_track"]


def _check_methods(methods: list[str]) -> list[str]:
    from gapflyt.bench.track import TRACK_METHODS

    for m in methods:
        if m not in TRACK_METHODS:
            fail(f"unknown tracking method {m!r}; valid: {', '.join(TRACK_METHODS)}")
    return methods


def _config(frames: int, width: int, height: int):
    from gapflyt.bench.detect import DetectionBenchConfig
    from gapflyt.bench.track import TrackBenchConfig

    if frames < 2:
        fail(f"--frames must be at least 2 (the reference and one more), got {frames}")
    if width < 32 or height < 32:
        fail(f"--width and --height must be at least 32 px, got {width}x{height}")
    return TrackBenchConfig(scan=DetectionBenchConfig(image_width=width, image_height=height), n_frames=frames)


def _write_track_csv(path: Path, records: list[dict]) -> None:
    """One row per frame, floats with 3 decimals."""
    from gapflyt.bench.track import FRAME_COLUMNS

    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=FRAME_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        for r in records:
            writer.writerow({k: (f"{v:.3f}" if isinstance(v, float) else v) for k, v in r.items()})


def _print_track_summary(seed: int, method: str, seq, records: list[dict], summary: dict, elapsed_s: float) -> None:
    console.print(
        escape(f"seed {seed}, {method}: {len(records)} frames at {seq.shape[1]}x{seq.shape[0]}, approach "
               f"{seq.speed_mps:.2f} m/s from Z_F {seq.z_foreground_m:.2f} m (Z_B {seq.z_background_m:.2f} m)"),
        highlight=False,
    )
    console.print(
        f"safe-point error: median {summary['err_median_px']:.2f} px, p95 {summary['err_p95_px']:.2f} px, "
        f"max {summary['err_max_px']:.2f} px (detection {summary['err_detection_px']:.2f} px); "
        f"resets F {summary['resets_foreground']}, B {summary['resets_background']}; "
        f"track losses {summary['track_losses']} ({summary['lost_frames']} frames); "
        f"median step {summary['median_ms']:.2f} ms; total {elapsed_s:.1f} s",
        highlight=False,
    )


def track(
    seed: Annotated[int, typer.Option(help="Seed of the random scene and approach.")] = 0,
    out: Annotated[Path, typer.Option(help="Output folder for track.csv and track.mp4.")] = Path("gapflyt-track"),
    frames: Annotated[int, typer.Option(help="Frames of the approach, the reference included.")] = 60,
    method: Annotated[str, typer.Option(help="Tracker: klt (ours), fast, orb, sift or gms.")] = "klt",
    video: Annotated[bool, typer.Option(help="Write the overlay video.")] = True,
    width: ImageWidthOption = IMAGE_WIDTH_PX,
    height: ImageHeightOption = IMAGE_HEIGHT_PX,
) -> None:
    """Scan and detect a seeded random gap, then track it while approaching.

    Writes OUT/track.csv (one row per frame) and OUT/track.mp4 (F blue, B
    green, O yellow, corners, x_s as a square, the true x_s as a white cross)
    and prints the error summary. Exits 3 when detection finds no gap.
    """
    from gapflyt.bench.track import make_tracker, render_track_sequence, run_tracker, summarize_track
    from gapflyt.viz.detection import overlay_tracking, save_mp4

    if seed < 0:
        fail(f"--seed must be >= 0, got {seed}")
    _check_methods([method])
    config = _config(frames, width, height)
    t0 = time.perf_counter()
    with exit_status_on_error():
        seq = render_track_sequence(seed, config)
    with exit_status_on_error("cannot start tracking on the detected opening: "):
        tracker = make_tracker(method, seq.images[0], seq.detection.opening, seq.fps)
    pictures = []

    def draw(k, step):
        if video:
            pictures.append(overlay_tracking(seq.images[k], step, seq.safe_points[k]))

    records = run_tracker(tracker, seq, on_step=draw)
    summary = summarize_track(records, config.loss_error_fraction * math.hypot(*seq.shape))
    output_folder(out)
    csv_path = out / "track.csv"
    _write_track_csv(csv_path, records)
    written = [str(csv_path)]
    if video:
        save_mp4(out / "track.mp4", pictures, fps=seq.fps)
        written.append(str(out / "track.mp4"))
    write_json(out / "summary.json", {"seed": seed, "method": method, **summary,
                                      "speed_mps": seq.speed_mps, "z_foreground_m": seq.z_foreground_m,
                                      "z_background_m": seq.z_background_m})
    _print_track_summary(seed, method, seq, records, summary, time.perf_counter() - t0)
    console.print(escape(f"wrote {', '.join(written)}, {out / 'summary.json'}"), highlight=False)


def _print_track_table(result: dict, frames: int, width: int, height: int) -> None:
    """The Table III analogue and the v_max formula it used."""
    from gapflyt.bench.track import VMAX_FORMULA

    n_ok = result["sequences"] - len(result["detection_failures"])
    table = Table(title=f"Tracking (Table III), {n_ok} sequences x {frames} frames, {height}x{width}")
    # Matching baselines share the tracker's robust (LMedS) expansion fit, the RANSAC of Table III.
    for col in ("Method", "ms/frame", "CPU ms", "err med px", "err p95 px", "losses", "lost fr.", "v_max m/s"):
        table.add_column(col, justify="left" if col == "Method" else "right")
    for r in result["rows"]:
        table.add_row(escape(r["label"]), f"{r['median_ms']:.2f}", f"{r['median_cpu_ms']:.2f}",
                      f"{r['err_median_px']:.2f}", f"{r['err_p95_px']:.2f}",
                      str(r["track_losses"]), str(r["lost_frames"]), f"{r['vmax_mps']:.2f}")
    console.print(table)
    vp = result["vmax_parameters"]
    console.print(
        escape(f"{VMAX_FORMULA}, Z_F = {vp['z_foreground_m']} m, Z_B = {vp['z_background_m']} m, "
               f"f = {vp['focal_px']:.1f} px, t_frame = median run time; a loss is a run of frames the tracker "
               f"reports LOST or with error > {result['loss_threshold_px']:.1f} px"),
        highlight=False,
    )


def bench_track(
    sequences: Annotated[int, typer.Option(help="Number of seeded approach sequences.")] = 8,
    first_seed: Annotated[int, typer.Option(help="Seed of the first sequence; consecutive seeds follow.")] = 0,
    frames: Annotated[int, typer.Option(help="Frames per approach, the reference included.")] = 60,
    methods: Annotated[Optional[list[str]], typer.Option("--method", help="Method to run (repeat); all by default.")] = None,
    workers: Annotated[int, typer.Option(help="Parallel worker processes (timings are cleanest with 1).")] = 1,
    width: ImageWidthOption = IMAGE_WIDTH_PX,
    height: ImageHeightOption = IMAGE_HEIGHT_PX,
    json_path: JsonOutOption = None,
) -> None:
    """KLT with FOE propagation against FAST, ORB, SIFT and GMS matching (the paper's Table III)."""
    from gapflyt.bench.track import TRACK_METHODS, run_track_benchmark

    if sequences < 1:
        fail(f"--sequences must be at least 1, got {sequences}")
    if workers < 1:
        fail(f"--workers must be at least 1, got {workers}")
    if first_seed < 0:
        fail(f"--first-seed must be >= 0, got {first_seed}")
    chosen = _check_methods(methods or list(TRACK_METHODS))
    config = _config(frames, width, height)
    t0 = time.perf_counter()
    with progress_bar(f"track {width}x{height}", sequences) as advance:
        result = run_track_benchmark(sequences, first_seed, config, chosen, workers, on_result=advance)
    result["wall_s"] = time.perf_counter() - t0
    _print_track_table(result, frames, width, height)
    if result["detection_failures"]:
        console.print(f"no gap detected (not tracked): seeds {result['detection_failures']}", highlight=False)
    m = result["machine"]
    console.print(
        escape(f"seeds {first_seed}..{first_seed + sequences - 1}; {m['machine']}; gapflyt {m['gapflyt']}, "
               f"OpenCV {m['opencv']}; {m['date']}; {result['wall_s']:.0f} s"),
        highlight=False,
    )
    if json_path:
        write_json(json_path, result)
    if len(result["detection_failures"]) == sequences:
        fail("no sequence had a detected gap, nothing was tracked", EXIT_NO_GAP)
