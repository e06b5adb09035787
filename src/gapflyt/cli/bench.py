"""``gapflyt bench detect``, ``bench table`` and ``bench flow``: the detection and flow benchmarks."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.table import Table

from gapflyt._shared.formatting import format_number
from gapflyt._shared.jsonio import write_json
from gapflyt._shared.limits import MAX_SCAN_FRAMES, MAX_TRIALS
from gapflyt.cli._common import (
    ImageHeightOption,
    ImageWidthOption,
    JsonOutOption,
    ResumeOption,
    check_count_option,
    check_output_file_option,
    check_seed_option,
    check_size_options,
    check_workers_option,
    console,
    exit_on_interrupt,
    exit_status_on_error,
    fail,
    progress_bar,
    resumed_trials,
)
from gapflyt.cli._detection_options import (
    FallbackFlowOption,
    PresetOption,
    ScanFramesOption,
    check_flow_name,
    check_refine_name,
    detection_params,
    fallback_name,
)
from gapflyt.constants import IMAGE_HEIGHT_PX, IMAGE_WIDTH_PX
from gapflyt.flow.backends import DEFAULT_FLOW_METHOD
from gapflyt.perception.detect import DEFAULT_FALLBACK_FLOW

__all__ = ["bench_detect", "bench_table", "bench_flow"]


def _print_detection_rows(rows: list[dict], title: str) -> None:
    table = Table(title=escape(title))
    for col in ("Method", "Run time (ms)", "DR", "AFN", "AFP", "mean IoU", "Trials"):
        table.add_column(col, justify="right" if col != "Method" else "left")
    for r in rows:
        table.add_row(
            escape(r["method"]), format_number(r["median_ms"], 1), format_number(r["dr"], 2),
            format_number(r["afn"]), format_number(r["afp"]), format_number(r["mean_iou"]), str(r["trials"]),
        )
    console.print(table)


def bench_detect(
    trials: Annotated[int, typer.Option(help="Number of seeded trials.")] = 150,
    first_seed: Annotated[Optional[int], typer.Option(
        help="Seed of the first trial; trials use consecutive seeds. Default 0, or with --suite shift "
             "1000 (its report seeds; tune on 0-149).", show_default=False)] = None,
    suite: Annotated[str, typer.Option(
        help="'default': the paper's random scenes; 'shift': held-out textures, N 1-8, any reference, "
             "250-450 px focal, drift, rotation, gray/JPEG/exposure/blur/noise, several, border-cut and no gaps "
             "(--n-frames does not apply).")] = "default",
    preset: PresetOption = None,
    flow: Annotated[str, typer.Option(help="Optical flow backend, or 'oracle' for the renderer's exact flow.")] = DEFAULT_FLOW_METHOD,
    fallback_flow: FallbackFlowOption = DEFAULT_FALLBACK_FLOW,
    no_refine: Annotated[bool, typer.Option("--no-refine", help="Skip boundary refinement.")] = False,
    refine: Annotated[str, typer.Option(help="Refinement method when refining.")] = "auto",
    width: ImageWidthOption = IMAGE_WIDTH_PX,
    height: ImageHeightOption = IMAGE_HEIGHT_PX,
    n_frames: ScanFramesOption = 4,
    workers: Annotated[int, typer.Option(help="Parallel worker processes (timings are cleanest with 1).")] = 1,
    json_path: JsonOutOption = None,
    resume: ResumeOption = None,
) -> None:
    """TS²P on seeded random scenes: run time, DR, AFN, AFP (the paper's Table II)."""
    from gapflyt.bench.detect import ORACLE_FLOW, DetectionBenchConfig, run_detection_benchmark

    first_seed = _first_seed(suite, first_seed)
    # Every option, the output path included, before any trial runs.
    check_flow_name(flow, allow_oracle=True)
    fallback = fallback_name(fallback_flow)
    refine_method = False if no_refine else check_refine_name(refine)
    check_count_option(trials, "--trials", 1, MAX_TRIALS)
    check_seed_option(first_seed, "--first-seed", trials)
    check_workers_option(workers)
    check_count_option(n_frames, "--n-frames", 1, MAX_SCAN_FRAMES)
    check_size_options(width, height)
    check_output_file_option(json_path, "--json")
    oracle = preset is None and flow == ORACLE_FLOW
    explicit = dict(fallback_flow=fallback, refine=refine_method, **({} if oracle else {"flow": flow}))
    if suite == "shift":
        if resume is not None:
            fail("--resume applies to the default suite (the shift suite's trials are quick to rerun)")
        if oracle:
            fail("--flow oracle is not available with --suite shift (its frames are degraded after rendering)")
        _bench_shift(trials, first_seed, detection_params(preset, **explicit), preset, (width, height), workers,
                     json_path)
        return
    params = detection_params(preset, **explicit)
    with exit_status_on_error():
        config = DetectionBenchConfig(detection=params, oracle_flow=oracle, image_width=width, image_height=height,
                                      n_frames=n_frames)
    from gapflyt.bench.executor import seed_list

    done = resumed_trials(resume, seed_list(first_seed, trials), config.describe())
    t0 = time.perf_counter()

    def finish(result: dict) -> dict:
        result["wall_s"] = time.perf_counter() - t0
        if preset is not None:
            result["method"] = f"{result['method']} [preset {preset}]"
            result["preset"] = preset
        return result

    with exit_on_interrupt(json_path, finish), progress_bar(f"{config.flow} {width}×{height}", trials) as advance:
        result = run_detection_benchmark(
            trials=trials, first_seed=first_seed, config=config, workers=workers, on_result=advance, done=done,
        )
    finish(result)
    _print_detection_rows([result], f"TS²P detection, {trials} trials, {width}×{height}, N={n_frames}")
    if result["ratio_to_reference"] is not None:
        console.print(escape(f"run time {result['ratio_to_reference']:.2f}× the reference ({result['median_ms']:.0f} ms "
                             f"/ {result['reference_ms']:.0f} ms: {result['reference']}); "
                             f"{result['ratio_to_reference_alone']:.2f}× the reference timed alone "
                             f"({result['reference_alone_ms']:.0f} ms)"), highlight=False)
    m = result["machine"]
    console.print(escape(f"seeds {first_seed}..{first_seed + trials - 1}; {m['machine']}; gapflyt {m['gapflyt']}, "
                         f"OpenCV {m['opencv']}; {m['date']}"), highlight=False)
    if json_path:
        write_json(json_path, result)


#: Values of ``bench detect --suite``.
DETECTION_SUITES = ("default", "shift")


def _first_seed(suite: str, first_seed: int | None) -> int:
    """The first seed of a run: as given, else the suite's default (the shift suite's report seeds)."""
    if suite not in DETECTION_SUITES:
        fail(f"--suite must be one of {', '.join(DETECTION_SUITES)}, got {suite!r}")
    if first_seed is not None:
        return first_seed
    from gapflyt.sim.shift import SHIFT_REPORT_SEEDS

    return SHIFT_REPORT_SEEDS.start if suite == "shift" else 0


def _bench_shift(trials: int, first_seed: int, params, preset, size: tuple[int, int], workers: int,
                 json_path) -> None:
    """``bench detect --suite shift``: run, print the totals, write the JSON."""
    from gapflyt.bench.shift import ShiftBenchConfig, run_shift_benchmark

    width, height = size
    with exit_status_on_error():
        config = ShiftBenchConfig(detection=params, image_width=width, image_height=height)
    t0 = time.perf_counter()
    with exit_status_on_error(), progress_bar(f"shift {width}x{height}", trials) as advance:
        result = run_shift_benchmark(trials=trials, first_seed=first_seed, config=config, workers=workers,
                                     on_result=advance)
    result["wall_s"] = time.perf_counter() - t0
    if preset is not None:
        result["method"] = f"{result['method']} [preset {preset}]"
        result["preset"] = preset
    if result["dr"] is not None:
        _print_detection_rows([result], f"TS²P on the shift suite ({result['split']} seeds), {trials} trials, "
                                        f"{width}x{height}; DR/AFN/AFP over {result['gap_scenes']} gap trials")
    console.print(escape(
        f"passed {result['passed']}/{trials}; no gap right {result['none_correct']}/{result['none_scenes']}, "
        f"cut gap right {result['partial_correct']}/{result['partial_scenes']}; seeds {first_seed}.."
        f"{first_seed + trials - 1}; {result['machine']['machine']}; {result['machine']['date']}"), highlight=False)
    if json_path:
        write_json(json_path, result)


def bench_table(
    results: Annotated[list[Path], typer.Argument(help="Benchmark JSON files written with --json.", show_default=False)],
    no_paper: Annotated[bool, typer.Option("--no-paper", help="Leave out the paper's Table II rows.")] = False,
) -> None:
    """Print detection (or flow) benchmark results as a Markdown table."""
    from gapflyt.bench.tables import detection_table_markdown, flow_table_markdown, load_results

    # Plain print: the Markdown goes to standard output as is, without rich's markup or wrapping.
    with exit_status_on_error():
        loaded = load_results(results)
        flow_results = [r for r in loaded if "rows" in r]
        detect_results = [r for r in loaded if "rows" not in r]
        if detect_results:
            print(detection_table_markdown(detect_results, with_paper=not no_paper))
        for r in flow_results:
            print(flow_table_markdown(r))


def _bench_stereo(methods) -> dict:
    """Flow EPE and Ξ edge precision/recall on the Middlebury motorcycle pair; prints and returns them."""
    from gapflyt.bench.stereo import run_stereo_checks

    with exit_status_on_error():
        result = run_stereo_checks(methods=methods)
    h, w = result["size"]
    table = Table(title=escape(f"Flow accuracy on {result['pair']} ({w}x{h}, flow = -disparity)"))
    for col in ("Method", "EPE (px)", "> 3 px", "Time (ms)"):
        table.add_column(col)
    for r in result["epe"]:
        table.add_row(escape(r["method"]), f"{r['epe_px']:.3f}", f"{100 * r['bad_3px']:.1f} %", f"{r['ms']:.1f}")
    console.print(table)
    xi = result["xi_edges"]
    console.print(escape(
        f"Ξ contour edges vs depth edges (jump > {xi['jump']:.0%} of the median disparity, matched within "
        f"{xi['tolerance_px']:.1f} px): precision {xi['precision']:.3f}, recall {xi['recall']:.3f} at Otsu's "
        f"threshold; best of the sweep: precision {xi['best_sweep']['precision']:.3f}, recall "
        f"{xi['best_sweep']['recall']:.3f} (Ξ percentile {xi['best_sweep']['percentile']:.0f})"), highlight=False)
    return result


def bench_flow(
    data_dir: Annotated[Path, typer.Option(help="Folder with FlyingChairs pairN_img0/1.ppm and pairN_flow.flo.")] = Path("../shared/data/flyingchairs-samples"),
    methods: Annotated[Optional[list[str]], typer.Option("--method", help="Backend to measure (repeat); all available by default.")] = None,
    stereo: Annotated[bool, typer.Option(
        "--stereo/--no-stereo", help="Also measure on the real Middlebury stereo pair shipped with scikit-image: "
                                     "EPE against its disparity (tvl1 only when named) and Ξ's depth-edge "
                                     "precision/recall.")] = True,
    json_path: JsonOutOption = None,
) -> None:
    """End-point error of every flow backend on FlyingChairs samples and on a real Middlebury stereo pair."""
    from gapflyt.flow.accuracy import flyingchairs_epe

    for m in methods or []:
        check_flow_name(m)
    check_output_file_option(json_path, "--json")
    with exit_status_on_error():
        rows = flyingchairs_epe(data_dir, methods=methods or None)
    table = Table(title=escape(f"Flow accuracy on {data_dir}"))
    for col in ("Method", "Pair", "EPE (px)", "Time (ms)"):
        table.add_column(col)
    for r in rows:
        table.add_row(escape(r["method"]), str(r["pair"]), f"{r['epe_px']:.3f}", f"{r['ms']:.1f}")
    console.print(table)
    stereo_result = _bench_stereo(methods or None) if stereo else None
    if json_path:
        from gapflyt.bench.record import machine_record

        write_json(json_path, {"rows": rows, "machine": machine_record(),
                               **({"stereo": stereo_result} if stereo_result else {})})
