"""``gapflyt track`` and ``gapflyt bench track``: tracking in recordings and rendered approach sequences."""

from __future__ import annotations

import contextlib
import csv
import math
import time
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.table import Table

from gapflyt._shared.jsonio import write_json
from gapflyt._shared.limits import MAX_SEQUENCE_FRAMES, check_count, check_image_size, check_sequence_size
from gapflyt.cli._common import (
    EXIT_NO_GAP,
    ImageHeightOption,
    ImageWidthOption,
    JsonOutOption,
    check_output_file_option,
    check_output_folder_option,
    check_seed_option,
    check_workers_option,
    console,
    exit_status_on_error,
    fail,
    no_gap,
    output_folder,
    progress_bar,
)
from gapflyt.cli._rerun_option import RerunOption, rerun_log
from gapflyt.cli._source_options import (
    CameraOption,
    HfovOption,
    RefIndexOption,
    SourcesArgument,
    StartOption,
    StartTimeOption,
    StepOption,
    TopicOption,
    UptiltOption,
)
from gapflyt.constants import IMAGE_HEIGHT_PX, IMAGE_WIDTH_PX
from gapflyt.errors import InvalidInputError
from gapflyt.vehicle.camera_mount import DEFAULT_CAMERA_UPTILT_DEG

__all__ = ["track", "bench_track"]


def _check_methods(methods: list[str]) -> list[str]:
    from gapflyt.bench.track import TRACK_METHODS

    for m in methods:
        if m not in TRACK_METHODS:
            fail(f"unknown tracking method {m!r}; valid: {', '.join(TRACK_METHODS)}")
    return methods


def _config(frames: int, width: int, height: int, frames_kept: bool):
    """The rendered approach's settings, checked before any work.

    `frames_kept`: the frames are held in memory (``bench track``, one pass
    per method), so frames × pixels is bounded too; ``track`` renders each
    frame as the tracker asks for it, so only the frame count (time) is.
    """
    from gapflyt.bench.detect import DetectionBenchConfig
    from gapflyt.bench.track import TrackBenchConfig

    if frames < 2:
        fail(f"--frames must be at least 2 (the reference and one more), got {frames}")
    if frames > MAX_SEQUENCE_FRAMES:
        fail(f"--frames must be at most {MAX_SEQUENCE_FRAMES} (a minute at 30 Hz), got {frames}")
    if width < 32 or height < 32:
        fail(f"--width and --height must be at least 32 px, got {width}×{height}")
    with exit_status_on_error():
        check_image_size(width, height, "--width × --height")
        check_count(frames, "--frames", 2, MAX_SEQUENCE_FRAMES)
        if frames_kept:
            check_sequence_size(frames, width, height, "--frames", "--width × --height")
    return TrackBenchConfig(scan=DetectionBenchConfig(image_width=width, image_height=height), n_frames=frames)


def _write_track_csv(path: Path, records: list[dict], columns=None) -> None:
    """One row per frame, floats with 3 decimals; `columns` default: the rendered approach's."""
    from gapflyt.bench.track import FRAME_COLUMNS

    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns or FRAME_COLUMNS, extrasaction="ignore")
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


#: Columns of ``track.csv`` for a recording, which has no ground truth.
RECORDING_COLUMNS = ("frame", "time_s", "x_s", "y_s", "n_foreground_corners", "n_background_corners",
                     "reset_foreground", "reset_background", "state", "derotated", "ms")


def _step_record(frame, step, derotated: bool, ms: float) -> dict:
    x, y = step.safe_point_filtered
    return {"frame": frame.index, "time_s": frame.time_s, "x_s": float(x), "y_s": float(y),
            "n_foreground_corners": step.n_foreground, "n_background_corners": step.n_background,
            "reset_foreground": bool(step.reset_foreground), "reset_background": bool(step.reset_background),
            "state": step.state.name, "derotated": derotated, "ms": ms}


def _even(picture):
    """An overlay cropped to even sides, as H.264's 4:2:0 sampling needs."""
    return picture[: picture.shape[0] // 2 * 2, : picture.shape[1] // 2 * 2]


def _start_recording_track(opened, scan_frames: int, ref_index: int, uptilt: float, method: str):
    """Detect on the first frames of the recording and start the tracker on the reference."""
    import itertools

    from gapflyt.bench.track import make_tracker
    from gapflyt.cli._source_options import camera_for
    from gapflyt.perception.detect import detect_gap
    from gapflyt.sources.scan import check_frame_sizes, recorded_scan

    frames = iter(opened.source)
    with exit_status_on_error():
        head = list(itertools.islice(frames, scan_frames + 1))
        if len(head) < 2:
            raise InvalidInputError(f"fewer than two images: tracking needs a scan of at least two frames "
                                    f"({len(head)} selected from {opened.source.spec})")
        check_frame_sizes(head)
        camera_for(opened, head[0].shape[1], head[0].shape[0])
        scan = recorded_scan(head, opened.camera, ref_index=ref_index, uptilt_deg=uptilt)
        det = detect_gap(scan.reference.image, scan.scan_images)
    if not det.found:
        no_gap(f"no gap found in the scan ({len(head)} frames from frame {head[0].index}): {det.reason}")
    with exit_status_on_error("cannot start tracking on the detected opening: "):
        tracker = make_tracker(method, scan.reference.image, det.opening, _frame_rate(head, opened))
    return scan, det, tracker, itertools.chain(head[ref_index + 1:], frames)


def _frame_rate(head, opened) -> float:
    """Frames per second of the selected frames: from their times, else the camera's nominal rate over --step."""
    from gapflyt.constants import CAMERA_FRAME_RATE_HZ

    times = [f.time_s for f in head if f.time_s is not None]
    if len(times) == len(head) and times[-1] > times[0]:
        return (len(times) - 1) / (times[-1] - times[0])
    return CAMERA_FRAME_RATE_HZ / opened.source.selection.step


def _tracked_pictures(tracker, scan, frames, records: list, video: bool, log=None, xi=None):
    """Step `tracker` through `frames`, appending a record each (logged to `log`, with the detection's Ξ `xi` on
    the reference); yield the overlays when `video`."""
    from gapflyt.sources.scan import derotate_frame
    from gapflyt.viz.detection import overlay_tracking

    records.append(_step_record(scan.reference, tracker.last_step, False, float("nan")))
    if log is not None:
        log.tracking_step(scan.reference.time_s, scan.reference.index, scan.reference.image, tracker.last_step, xi)
    if video:
        yield _even(overlay_tracking(scan.reference.image, tracker.last_step))
    previous = scan.reference.time_s
    for frame in frames:
        frame, derotated = derotate_frame(frame, scan)
        dt = frame.time_s - previous if frame.time_s is not None and previous is not None else None
        t0 = time.perf_counter()
        step = tracker.step(frame.image, dt=dt if dt is not None and dt > 0 else None)
        records.append(_step_record(frame, step, derotated, (time.perf_counter() - t0) * 1e3))
        if log is not None:
            log.tracking_step(frame.time_s, frame.index, frame.image, step)
        previous = frame.time_s
        if video:
            yield _even(overlay_tracking(frame.image, step))


def _write_tracking_outputs(out: Path, pictures, records: list, fps: float, video: bool,
                            columns=RECORDING_COLUMNS) -> list[Path]:
    """Run the tracking (through `pictures`, streamed) into OUT/track.mp4; then OUT/track.csv; atomically."""
    import os

    from gapflyt.sources.video import write_video

    written = []
    partial = out / ".track.partial.mp4"
    try:
        with exit_status_on_error("while tracking: "):
            if video:
                write_video(partial, pictures, fps)
            else:
                for _ in pictures:
                    pass
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    if video:
        os.replace(partial, out / "track.mp4")
        written.append(out / "track.mp4")
    csv_partial = out / ".track.partial.csv"
    _write_track_csv(csv_partial, records, columns)
    os.replace(csv_partial, out / "track.csv")
    return [out / "track.csv", *written]


def _track_recording(opened, out: Path, method: str, video: bool, scan_frames: int, ref_index: int,
                     uptilt: float, log=None) -> None:
    """``gapflyt track SOURCE``: detect on the first frames of a recording, then track through the rest."""
    from gapflyt.cli._source_options import camera_record, print_notes

    t0 = time.perf_counter()
    scan, det, tracker, rest = _start_recording_track(opened, scan_frames, ref_index, uptilt, method)
    # Tracking needs no metric size, so the scan's note that there is none is left out.
    print_notes(opened.notes + [n for n in scan.notes if not n.startswith("no metric size")])
    output_folder(out)
    records: list[dict] = []
    with log if log is not None else contextlib.nullcontext():
        written = _write_tracking_outputs(out, _tracked_pictures(tracker, scan, rest, records, video, log, det.xi),
                                           records, tracker.fps, video)
    states = [r["state"] for r in records[1:]]
    summary = {"source": opened.source.spec, "source_kind": opened.source.source_kind, "method": method,
               "reference_index": scan.reference.index, "frames_tracked": len(states),
               "states": {s: states.count(s) for s in sorted(set(states))}, "fps": tracker.fps,
               "camera": camera_record(opened), "derotated": scan.derotated, "notes": opened.notes + list(scan.notes),
               "detection": det.summary()}
    write_json(out / "summary.json", summary)
    last = records[-1]
    console.print(escape(
        f"{method}: gap detected in frame {scan.reference.index} ({det.area_px} px), tracked through "
        f"{len(states)} frames ({', '.join(f'{k} {v}' for k, v in summary['states'].items()) or 'none'}); "
        f"last safe point ({last['x_s']:.1f}, {last['y_s']:.1f}) px in frame {last['frame']}; "
        f"{time.perf_counter() - t0:.1f} s"), highlight=False)
    console.print(escape(f"wrote {', '.join(str(p) for p in written)}, {out / 'summary.json'}"), highlight=False)


def track(
    sources: SourcesArgument = None,
    seed: Annotated[int, typer.Option(help="Without SOURCE: seed of the random scene and approach.")] = 0,
    out: Annotated[Path, typer.Option(help="Output folder for track.csv and track.mp4.")] = Path("gapflyt-track"),
    frames: Annotated[Optional[int], typer.Option(
        help="With SOURCE: number of frames to read (default: all). Without: frames of the rendered approach, "
             "the reference included (default: 60).", show_default=False)] = None,
    method: Annotated[str, typer.Option(help="Tracker: klt (ours), fast, orb, sift or gms.")] = "klt",
    video: Annotated[bool, typer.Option(help="Write the overlay video.")] = True,
    start: StartOption = None,
    start_time: StartTimeOption = None,
    step: StepOption = 1,
    topic: TopicOption = None,
    camera: CameraOption = None,
    scan_frames: Annotated[int, typer.Option(
        help="With SOURCE: N, the frames after the first that form the scan the gap is detected in.")] = 4,
    ref_index: RefIndexOption = 0,
    hfov: HfovOption = None,
    uptilt: UptiltOption = DEFAULT_CAMERA_UPTILT_DEG,
    width: ImageWidthOption = IMAGE_WIDTH_PX,
    height: ImageHeightOption = IMAGE_HEIGHT_PX,
    rerun: RerunOption = None,
) -> None:
    """Track a gap: in a recording (SOURCE), or in a seeded random scene rendered while approaching.

    With SOURCE (images, a folder, a glob, a video or a bag): the gap is
    detected in the first N+1 selected frames (--scan-frames; the reference is
    the first, or --ref-index), then tracked from the reference through every
    later frame, derotated with the recorded attitude when there is one.
    Without SOURCE: a seeded scene is scanned, detected and approached, and the
    error to the true safe point is reported.

    Writes OUT/track.csv (one row per frame), OUT/track.mp4 (F blue, B green,
    O yellow, corners, x_s as a square; the true x_s as a white cross when
    rendered) and OUT/summary.json. Exits 3 when detection finds no gap.
    """
    _check_methods([method])
    log = rerun_log(rerun, "gapflyt-track")
    if sources:
        from gapflyt.cli._source_options import open_frames

        if scan_frames < 1:
            fail(f"--scan-frames must be at least 1, got {scan_frames}")
        if ref_index > scan_frames:
            fail(f"--ref-index must be one of the scan's frames, 0..{scan_frames}, got {ref_index}")
        opened = open_frames(sources, start=start, start_time=start_time, frames=frames, step=step, topic=topic,
                             camera=camera, hfov=hfov)
        _track_recording(opened, out, method, video, scan_frames, ref_index, uptilt, log)
        return
    _track_rendered(seed, out, 60 if frames is None else frames, method, video, width, height, log)


def _track_rendered(seed: int, out: Path, frames: int, method: str, video: bool, width: int, height: int,
                    log=None) -> None:
    """``gapflyt track`` without SOURCE: a seeded random scene, scanned, detected and approached.

    Each approach frame is rendered when the tracker asks for it and its
    overlay goes straight into the video, so memory does not grow with
    --frames.
    """
    from gapflyt.bench.track import FRAME_COLUMNS, make_tracker, render_track_sequence, summarize_track

    check_seed_option(seed)
    config = _config(frames, width, height, frames_kept=False)
    check_output_folder_option(out, "--out")
    t0 = time.perf_counter()
    with exit_status_on_error():
        seq = render_track_sequence(seed, config)
    with exit_status_on_error("cannot start tracking on the detected opening: "):
        tracker = make_tracker(method, seq.reference.image, seq.detection.opening, seq.fps)
    output_folder(out)
    records: list[dict] = []
    with log if log is not None else contextlib.nullcontext():
        written = _write_tracking_outputs(out, _rendered_pictures(tracker, seq, records, video, log), records,
                                          seq.fps, video, FRAME_COLUMNS)
    summary = summarize_track(records, config.loss_error_fraction * math.hypot(*seq.shape))
    write_json(out / "summary.json", {"seed": seed, "method": method, **summary,
                                      "speed_mps": seq.speed_mps, "z_foreground_m": seq.z_foreground_m,
                                      "z_background_m": seq.z_background_m})
    _print_track_summary(seed, method, seq, records, summary, time.perf_counter() - t0)
    console.print(escape(f"wrote {', '.join(str(p) for p in written)}, {out / 'summary.json'}"), highlight=False)


def _rendered_pictures(tracker, seq, records: list, video: bool, log=None):
    """Track `seq` frame by frame into `records` (logged to `log`); yield the overlays when `video`.

    The video encoder pulls the next overlay, which renders and tracks the
    next frame: one frame at a time is in memory.
    """
    from gapflyt.bench.track import iter_tracker
    from gapflyt.viz.detection import overlay_tracking

    for frame, step, record in iter_tracker(tracker, seq):
        records.append(record)
        if log is not None:
            log.tracking_step(record["time_s"], record["frame"], frame.image, step,
                              seq.detection.xi if record["frame"] == 0 else None)
        if video:
            yield _even(overlay_tracking(frame.image, step, frame.safe_point))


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
    check_workers_option(workers)
    check_seed_option(first_seed, "--first-seed", sequences)
    check_output_file_option(json_path, "--json")
    chosen = _check_methods(methods or list(TRACK_METHODS))
    config = _config(frames, width, height, frames_kept=True)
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
