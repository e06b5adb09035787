"""``gapflyt bench read``: what reading a recording costs per frame, against detecting in it.

Issue 11 asks that decoding plus frame selection, for a 640×480 H.264 video
and for a bag, be at most 15 % of the detection time per frame. Both are
measured in the same run on the same machine: the reading by
:func:`gapflyt.sources.bench.bench_reading`, the detection by TS²P on a
rendered scan of that size (the reference and N scan frames), divided by its
N + 1 frames.
"""

from __future__ import annotations

import time
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from gapflyt._shared.jsonio import write_json
from gapflyt.cli._common import JsonOutOption, console, exit_status_on_error, fail

__all__ = ["bench_read", "detection_ms_per_frame", "READ_BUDGET_FRACTION"]

#: Reading may cost at most this fraction of the detection time per frame (issue 11).
READ_BUDGET_FRACTION = 0.15


def detection_ms_per_frame(width: int, height: int, n_frames: int, repeats: int) -> tuple[float, float]:
    """Best-of-`repeats` TS²P time on a rendered `width` x `height` scan, per frame of the scan, ms: wall and CPU."""
    from gapflyt import sim
    from gapflyt.perception.detect import detect_gap

    frames, ref = sim.simulate_scan(sim.make_scene(), n_frames=n_frames, width=width, height=height,
                                    noise_sigma=2.0)
    reference = frames[ref].image
    others = [f.image for i, f in enumerate(frames) if i != ref]
    best = best_cpu = float("inf")
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        detect_gap(reference, others)
        best, best_cpu = min(best, time.perf_counter() - t0), min(best_cpu, time.process_time() - c0)
    return best * 1e3 / (n_frames + 1), best_cpu * 1e3 / (n_frames + 1)


def bench_read(
    frames: Annotated[int, typer.Option(help="Frames in each recording written for the test.")] = 60,
    width: Annotated[int, typer.Option(help="Frame width, px.")] = 640,
    height: Annotated[int, typer.Option(help="Frame height, px.")] = 480,
    step: Annotated[int, typer.Option(help="Selection step (every M-th frame from frames // 4).")] = 2,
    n_frames: Annotated[int, typer.Option(help="N, scan frames of the detection besides the reference.")] = 4,
    repeats: Annotated[int, typer.Option(help="Repetitions; the best is reported.")] = 3,
    json_path: JsonOutOption = None,
) -> None:
    """Reading cost (decode + selection) per frame of a video and of bags, against TS²P's per frame.

    "ms/frame" spreads the opening (video probe, bag scan) over the frames
    read; "after open" is the decoding and selection alone, what a long
    recording costs per frame. The opening is paid once per source, so it
    is also given against one detection (the reference and N scan frames,
    the least a command reads a source for): "open / one detection".
    """
    from gapflyt.bench.record import machine_record
    from gapflyt.sources.bench import bench_reading

    if min(frames, step, n_frames, repeats) < 1 or frames < 4:
        fail("--frames must be at least 4, and --step, --n-frames and --repeats at least 1")
    if width < 32 or height < 32 or width % 2 or height % 2:
        fail(f"--width and --height must be even and at least 32 px (H.264), got {width}x{height}")
    with exit_status_on_error():
        # Detection timed before and after the reading, the faster kept: the machine's load changes
        # over a run, and the faster detection is the harder reference for the reading.
        detect_before = detection_ms_per_frame(width, height, n_frames, repeats)
        rows = bench_reading(frames=frames, width=width, height=height, step=step, repeats=repeats)
        detect_after = detection_ms_per_frame(width, height, n_frames, repeats)
    detect_ms, detect_cpu_ms = (min(a, b) for a, b in zip(detect_before, detect_after))
    scan_ms = detect_ms * (n_frames + 1)
    for r in rows:
        r["fraction_of_detection"] = r["ms_per_frame"] / detect_ms
        r["cpu_fraction_of_detection"] = r["cpu_ms_per_frame"] / detect_cpu_ms
        r["fraction_after_open"] = r["ms_per_frame_after_open"] / detect_ms
        r["open_fraction_of_one_detection"] = r["open_ms"] / scan_ms
        r["within_budget"] = r["fraction_of_detection"] <= READ_BUDGET_FRACTION
    table = Table(title=escape(f"Reading vs TS²P detection per frame, {width}x{height}"))
    for col in ("Source", "Frames read", "MB", "open ms", "open / one detection", "ms/frame", "x detection",
                "ms/frame after open", "x detection after open", "CPU x detection"):
        table.add_column(col, justify="left" if col == "Source" else "right")
    for r in rows:
        table.add_row(escape(r["source"]), str(r["frames_read"]), f"{r['megabytes']:.1f}", f"{r['open_ms']:.0f}",
                      f"{r['open_fraction_of_one_detection']:.3f}",
                      f"{r['ms_per_frame']:.2f}", f"{r['fraction_of_detection']:.3f}",
                      f"{r['ms_per_frame_after_open']:.2f}", f"{r['fraction_after_open']:.3f}",
                      f"{r['cpu_fraction_of_detection']:.3f}")
    console.print(table)
    m = machine_record()
    console.print(escape(
        f"detection: {detect_ms:.1f} ms per frame, CPU {detect_cpu_ms:.1f} ms "
        f"(TS²P default on a rendered {width}x{height} scan, N={n_frames}, "
        f"best of {repeats}); budget {READ_BUDGET_FRACTION:.0%} of it; {m['machine']}; {m['date']}"),
        highlight=False)
    if json_path:
        write_json(json_path, {"rows": rows, "detection_ms_per_frame": detect_ms,
                               "detection_cpu_ms_per_frame": detect_cpu_ms,
                               "budget_fraction": READ_BUDGET_FRACTION,
                               "parameters": {"frames": frames, "width": width, "height": height, "step": step,
                                              "n_frames": n_frames, "repeats": repeats},
                               "machine": m})
