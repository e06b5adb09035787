"""The ``gapflyt`` command line tool.

Exit status: 0 success, 2 bad input (with a message naming the problem),
3 no gap found (with a one-line reason).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from gapflyt.errors import GapflytError, InvalidInputError
from gapflyt.flow.backends import DEFAULT_FLOW_METHOD
from gapflyt.perception.detect import DEFAULT_FALLBACK_FLOW

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_NO_GAP = 3

app = typer.Typer(
    name="gapflyt",
    help="Find an unknown gap with one moving camera (TS²P) and fly through it.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(help="Benchmarks that reproduce the paper's tables.", no_args_is_help=True)
app.add_typer(bench_app, name="bench")

console = Console(soft_wrap=True)
err_console = Console(stderr=True, soft_wrap=True)


def _fail(message: str, code: int = EXIT_BAD_INPUT) -> None:
    err_console.print(f"[bold red]error:[/] {message}", highlight=False)
    raise typer.Exit(code)


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _write_json(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=2, default=_json_default))


def _check_flow_name(flow: str, allow_oracle: bool = False) -> None:
    from gapflyt.bench.detect import ORACLE_FLOW
    from gapflyt.flow.backends import available_methods

    valid = available_methods() + ([ORACLE_FLOW] if allow_oracle else [])
    if flow not in valid:
        _fail(f"unknown flow method {flow!r}; valid: {', '.join(valid)}")


def _preset_options(name: str) -> dict:
    from gapflyt.perception.detect import detection_preset

    try:
        return detection_preset(name)
    except InvalidInputError as exc:
        _fail(str(exc))


def _fallback_name(name: str) -> str | None:
    if name == "none":
        return None
    _check_flow_name(name)
    return name


def _check_refine_name(refine: str) -> str | bool:
    from gapflyt.perception.refine import REFINE_METHODS

    if refine == "none":
        return False
    if refine not in REFINE_METHODS:
        _fail(f"unknown refinement {refine!r}; valid: none, {', '.join(REFINE_METHODS)}")
    return refine


@app.command()
def detect(
    reference: Annotated[Path, typer.Argument(help="Reference frame (the whole gap in view).", show_default=False)],
    frames: Annotated[Optional[list[Path]], typer.Argument(help="One or more scan frames.", show_default=False)] = None,
    preset: Annotated[Optional[str], typer.Option(help="default, accurate or fast; overrides --flow/--fallback-flow/--refine.")] = None,
    flow: Annotated[str, typer.Option(help="Optical flow backend.")] = DEFAULT_FLOW_METHOD,
    fallback_flow: Annotated[str, typer.Option(help="Backend of a second attempt when nothing is found ('none' for one attempt).")] = DEFAULT_FALLBACK_FLOW,
    refine: Annotated[str, typer.Option(help="Boundary refinement: auto, layers, layers+grabcut, grabcut or none.")] = "auto",
    out_mask: Annotated[Optional[Path], typer.Option(help="Write O as an 8-bit PNG (255 inside).")] = None,
    out_json: Annotated[Optional[Path], typer.Option(help="Write contour, centroid, median, timings, parameters.")] = None,
    out_xi: Annotated[Optional[Path], typer.Option(help="Write Ξ as a colour PNG.")] = None,
    out_overlay: Annotated[Optional[Path], typer.Option(help="Write the opening drawn on the reference frame.")] = None,
) -> None:
    """Detect the gap in REFERENCE from the parallax to FRAME [FRAME ...] (TS²P)."""
    from gapflyt._shared.imagefiles import read_image, write_mask_png
    from gapflyt.perception.detect import detect_gap
    from gapflyt.viz.detection import overlay_opening, save_png, xi_to_color

    _check_flow_name(flow)
    options = dict(flow=flow, fallback_flow=_fallback_name(fallback_flow), refine=_check_refine_name(refine))
    if preset is not None:
        options = _preset_options(preset)
    frames = frames or []
    if not frames:
        _fail("fewer than two images: give the reference frame and at least one scan frame")
    try:
        ref_img = read_image(reference)
        frame_imgs = [read_image(p) for p in frames]
        names = [str(reference)] + [str(p) for p in frames]
        shapes = {img.shape[:2] for img in [ref_img, *frame_imgs]}
        if len(shapes) > 1:
            sizes = ", ".join(f"{n}: {i.shape[0]}x{i.shape[1]}" for n, i in zip(names, [ref_img, *frame_imgs]))
            raise InvalidInputError(f"frame sizes differ ({sizes})")
        det = detect_gap(ref_img, frame_imgs, **options)
    except InvalidInputError as exc:
        _fail(str(exc))
    except GapflytError as exc:  # pragma: no cover - other library errors
        _fail(str(exc))
    if out_xi:
        save_png(out_xi, xi_to_color(det.xi))
    if out_json:
        _write_json(out_json, {"reference": str(reference), "frames": [str(p) for p in frames], **det.summary()})
    if not det.found:
        err_console.print(f"no gap found: {det.reason}", highlight=False)
        raise typer.Exit(EXIT_NO_GAP)
    if out_mask:
        write_mask_png(out_mask, det.opening)
    if out_overlay:
        save_png(out_overlay, overlay_opening(ref_img, det.opening, contour=det.contour))
    cx, cy = det.centroid
    mx, my = det.median_point
    console.print(
        f"gap found: {det.area_px} px, centroid ({cx:.1f}, {cy:.1f}), median ({mx:.1f}, {my:.1f}), "
        f"confidence {det.confidence:.2f}, {det.timings_ms['total']:.1f} ms",
        highlight=False,
    )


@app.command()
def scene(
    seed: Annotated[int, typer.Option(help="Seed of the random scene.")] = 0,
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("gapflyt-scene"),
    n_frames: Annotated[int, typer.Option(help="N, scan frames besides the reference.")] = 4,
    width: Annotated[int, typer.Option(help="Image width, px.")] = 576,
    height: Annotated[int, typer.Option(help="Image height, px.")] = 384,
) -> None:
    """Render a seeded random scene's scan: frames (PNG), G (PNG mask) and scene.json."""
    from gapflyt import sim
    from gapflyt.bench.detect import DetectionBenchConfig, render_trial_scan

    if n_frames < 1:
        _fail(f"--n-frames must be at least 1, got {n_frames}")
    try:
        config = DetectionBenchConfig(image_width=width, image_height=height, n_frames=n_frames)
        scene_obj, frames, ref_index = render_trial_scan(seed, config)
        sim.write_scene_files(out, scene_obj, frames[0].camera, frames, [f.pose for f in frames], ref_index, seed)
    except InvalidInputError as exc:
        _fail(str(exc))
    console.print(f"wrote {len(frames)} frames, gt_mask.png and scene.json to {out} (reference: frame_{ref_index:02d}.png)")


def _print_detection_rows(rows: list[dict], title: str) -> None:
    table = Table(title=title)
    for col in ("Method", "Run time (ms)", "DR", "AFN", "AFP", "mean IoU", "Trials"):
        table.add_column(col, justify="right" if col != "Method" else "left")
    for r in rows:
        table.add_row(
            r["method"], f"{r['median_ms']:.1f}", f"{r['dr']:.2f}", f"{r['afn']:.3f}", f"{r['afp']:.3f}",
            f"{r['mean_iou']:.3f}", str(r["trials"]),
        )
    console.print(table)


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="Output folder for the pictures and the flight.")] = Path("gapflyt-demo"),
    seed: Annotated[int, typer.Option(help="Seed of the sensor noise and the wind.")] = 0,
    no_flight: Annotated[bool, typer.Option("--no-flight", help="Stop after the detection.")] = False,
) -> None:
    """The GapFlyt mission on the embedded default scene: scan, detect (Ξ, overlay, DR/AFN/AFP), fly through."""
    from gapflyt import sim
    from gapflyt.perception.detect import detect_gap
    from gapflyt.perception.metrics import aggregate, score_detection
    from gapflyt.viz.detection import overlay_detection, save_png, xi_to_color

    scene_obj = sim.make_scene()
    camera = sim.PinholeCamera.from_hfov()
    poses = sim.scan_poses(sim.Pose.looking_forward(np.zeros(3)), n_frames=4, step_m=0.03)
    frames = sim.render_scan(scene_obj, camera, poses, effects=sim.Effects(noise_sigma=2.0), seed=seed)
    ref_index = sim.reference_index(4)
    ref = frames[ref_index]
    det = detect_gap(ref.image, [f.image for i, f in enumerate(frames) if i != ref_index])
    out.mkdir(parents=True, exist_ok=True)
    save_png(out / "reference.png", ref.image)
    save_png(out / "xi.png", xi_to_color(det.xi))
    save_png(out / "inverse_flow.png", xi_to_color(det.depth_proxy))
    save_png(out / "overlay.png", overlay_detection(ref.image, ref.gap_mask, det.opening, contour=det.contour))
    score = score_detection(ref.gap_mask, det.opening)
    stats = aggregate([score])
    console.print(f"1. detection on the default scene: {scene_obj.shape} gap, 4 scan frames, 576x384")
    console.print(
        f"found={det.found}  coverage={score.coverage:.3f}  DR={stats.dr:.2f}  AFN={score.false_negative:.3f}  "
        f"AFP={score.false_positive:.3f}  IoU={score.iou:.3f}  time={det.timings_ms['total']:.1f} ms",
        highlight=False,
    )
    console.print(
        f"wrote {out / 'xi.png'} (Ξ), {out / 'inverse_flow.png'} (inverse stacked flow), "
        f"{out / 'overlay.png'} (green G∩O, yellow missed, red false)"
    )
    if no_flight:
        return
    from gapflyt.cli.fly import fly_and_report
    from gapflyt.mission.mission import MissionConfig
    from gapflyt.sim.flight import default_flight_scene

    console.print("2. the mission on the same gap: hover, scan, detect, servo, traverse")
    fly_and_report(default_flight_scene(), MissionConfig(), seed, out)


@bench_app.command("detect")
def bench_detect(
    trials: Annotated[int, typer.Option(help="Number of seeded trials.")] = 150,
    first_seed: Annotated[int, typer.Option(help="Seed of the first trial; trials use consecutive seeds.")] = 0,
    preset: Annotated[Optional[str], typer.Option(help="default, accurate or fast; overrides --flow/--fallback-flow/--refine.")] = None,
    flow: Annotated[str, typer.Option(help="Optical flow backend, or 'oracle' for the renderer's exact flow.")] = DEFAULT_FLOW_METHOD,
    fallback_flow: Annotated[str, typer.Option(help="Backend of a second attempt when nothing is found ('none' for one attempt).")] = DEFAULT_FALLBACK_FLOW,
    no_refine: Annotated[bool, typer.Option("--no-refine", help="Skip boundary refinement.")] = False,
    refine: Annotated[str, typer.Option(help="Refinement method when refining.")] = "auto",
    width: Annotated[int, typer.Option(help="Image width, px.")] = 576,
    height: Annotated[int, typer.Option(help="Image height, px.")] = 384,
    n_frames: Annotated[int, typer.Option(help="N, scan frames besides the reference.")] = 4,
    workers: Annotated[int, typer.Option(help="Parallel worker processes (timings are cleanest with 1).")] = 1,
    json_path: Annotated[Optional[Path], typer.Option("--json", help="Write the results as JSON.")] = None,
) -> None:
    """TS²P on seeded random scenes: run time, DR, AFN, AFP (the paper's Table II)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from gapflyt.bench.detect import DetectionBenchConfig, run_detection_benchmark

    _check_flow_name(flow, allow_oracle=True)
    fallback = _fallback_name(fallback_flow)
    refine_method = False if no_refine else _check_refine_name(refine)
    if trials < 1 or workers < 1 or n_frames < 1:
        _fail("--trials, --workers and --n-frames must be at least 1")
    options = dict(flow=flow, fallback_flow=fallback, refine=refine_method)
    if preset is not None:
        options = _preset_options(preset)
    config = DetectionBenchConfig(**options, image_width=width, image_height=height, n_frames=n_frames)
    t0 = time.perf_counter()
    with Progress("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=err_console) as progress:
        task = progress.add_task(f"{config.flow} {width}x{height}", total=trials)
        result = run_detection_benchmark(
            trials=trials, first_seed=first_seed, config=config, workers=workers,
            on_result=lambda _r: progress.advance(task),
        )
    result["wall_s"] = time.perf_counter() - t0
    if preset is not None:
        result["method"] = f"{result['method']} [preset {preset}]"
        result["preset"] = preset
    _print_detection_rows([result], f"TS²P detection, {trials} trials, {height}x{width}, N={n_frames}")
    m = result["machine"]
    console.print(f"seeds {first_seed}..{first_seed + trials - 1}; {m['machine']}; gapflyt {m['gapflyt']}, OpenCV {m['opencv']}; {m['date']}", highlight=False)
    if json_path:
        _write_json(json_path, result)


@bench_app.command("table")
def bench_table(
    results: Annotated[list[Path], typer.Argument(help="Benchmark JSON files written with --json.", show_default=False)],
    no_paper: Annotated[bool, typer.Option("--no-paper", help="Leave out the paper's Table II rows.")] = False,
) -> None:
    """Print detection (or flow) benchmark results as a Markdown table."""
    from gapflyt.bench.tables import (
        detection_table_markdown,
        flow_table_markdown,
        load_results,
    )

    try:
        loaded = load_results(results)
        flow_results = [r for r in loaded if "rows" in r]
        detect_results = [r for r in loaded if "rows" not in r]
        if detect_results:
            print(detection_table_markdown(detect_results, with_paper=not no_paper))
        for r in flow_results:
            print(flow_table_markdown(r))
    except InvalidInputError as exc:
        _fail(str(exc))


@bench_app.command("flow")
def bench_flow(
    data_dir: Annotated[Path, typer.Option(help="Folder with FlyingChairs pairN_img0/1.ppm and pairN_flow.flo.")] = Path("../shared/data/flyingchairs-samples"),
    methods: Annotated[Optional[list[str]], typer.Option("--method", help="Backend to measure (repeat); all available by default.")] = None,
    json_path: Annotated[Optional[Path], typer.Option("--json", help="Write the results as JSON.")] = None,
) -> None:
    """End-point error of every flow backend on FlyingChairs samples."""
    from gapflyt.flow.accuracy import flyingchairs_epe

    for m in methods or []:
        _check_flow_name(m)
    try:
        rows = flyingchairs_epe(data_dir, methods=methods or None)
    except InvalidInputError as exc:
        _fail(str(exc))
    table = Table(title=f"Flow accuracy on {data_dir}")
    for col in ("Method", "Pair", "EPE (px)", "Time (ms)"):
        table.add_column(col)
    for r in rows:
        table.add_row(r["method"], str(r["pair"]), f"{r['epe_px']:.3f}", f"{r['ms']:.1f}")
    console.print(table)
    if json_path:
        from gapflyt.bench.record import machine_record

        _write_json(json_path, {"rows": rows, "machine": machine_record()})


# Commands of the later pipeline stages live in their own modules and register
# themselves on `app` / `bench_app` when imported here.
# (add one import line per module below)
from gapflyt.cli import fly as cli_fly  # noqa: E402,F401
from gapflyt.cli import report as cli_report  # noqa: E402,F401
from gapflyt.cli import track as cli_track  # noqa: E402,F401


def main() -> None:  # pragma: no cover - entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
