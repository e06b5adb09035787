"""``gapflyt detect``, ``gapflyt scene`` and ``gapflyt demo``: TS²P on recordings and rendered scenes."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape

from gapflyt._shared.jsonio import dumps
from gapflyt._shared.limits import MAX_SCAN_FRAMES
from gapflyt.cli._common import (
    ImageHeightOption,
    ImageWidthOption,
    check_count_option,
    check_output_files,
    check_output_folder_option,
    check_seed_option,
    check_size_options,
    console,
    exit_status_on_error,
    fail,
    no_gap,
    output_folder,
    write_outputs,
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
    camera_for,
    camera_record,
    open_frames,
    parse_vehicle_size,
    print_notes,
)
from gapflyt.constants import IMAGE_HEIGHT_PX, IMAGE_WIDTH_PX
from gapflyt.errors import InvalidInputError
from gapflyt.flow.backends import DEFAULT_FLOW_METHOD
from gapflyt.mission.config import MissionConfig
from gapflyt.perception.detect import DEFAULT_FALLBACK_FLOW
from gapflyt.vehicle.camera_mount import DEFAULT_CAMERA_UPTILT_DEG

__all__ = ["detect", "scene", "demo"]


#: Frames a video or bag gives ``detect`` without ``--frames``: the reference and the mission's N scan frames.
DEFAULT_RECORDING_FRAMES = MissionConfig().scan_frames + 1

VehicleSizeOption = Annotated[Optional[str], typer.Option(
    help="The vehicle's width x height, metres (e.g. 0.38x0.12) (default: the Bebop 2's).", show_default=False)]
MarginOption = Annotated[float, typer.Option(help="Clearance required on every side of the vehicle, metres.")]


def _read_scan(opened, ref_index: int, uptilt_deg: float):
    """The selected frames as a RecordedScan (derotated, with camera poses when the recording has them)."""
    import itertools

    from gapflyt._shared.limits import MAX_SCAN_FRAMES
    from gapflyt.sources.scan import check_frame_sizes, recorded_scan

    # Read one past the limit, so a folder of thousands of images fails at once instead of filling the memory.
    frames = list(itertools.islice(opened.source, MAX_SCAN_FRAMES + 2))
    if len(frames) > MAX_SCAN_FRAMES + 1:
        raise InvalidInputError(f"more than {MAX_SCAN_FRAMES + 1} frames selected from {opened.source.spec}: a scan "
                                f"is the reference and at most {MAX_SCAN_FRAMES} more; choose with --frames/--step")
    if len(frames) < 2:
        raise InvalidInputError(f"fewer than two images: give the reference frame and at least one scan frame "
                                f"({len(frames)} selected from {opened.source.spec})")
    check_frame_sizes(frames)
    height, width = frames[0].shape
    camera_for(opened, width, height)
    return recorded_scan(frames, opened.camera, ref_index=ref_index, uptilt_deg=uptilt_deg)


def _measure(det, scan, body, margin_m: float):
    """The gap's metric size from the recorded translations, or None and why not."""
    from gapflyt.perception.gapsize import metric_gap_size, scan_translations, wall_depth_from_scan

    if not scan.has_odometry:
        return None, next(n for n in scan.notes if n.startswith("no metric size"))
    translations = scan_translations(scan.reference_pose, scan.scan_poses)
    try:
        depth = wall_depth_from_scan(det.mean_flow_magnitude, det.opening, translations, scan.camera)
        return metric_gap_size(det.opening, depth, scan.camera, body, margin_m), None
    except InvalidInputError as exc:
        return None, f"no metric size: {exc}"


def _detection_record(opened, scan, det, size, why_not: str | None, vehicle: tuple) -> dict:
    """Everything ``--out-json`` holds: the source, the frames, the camera, the notes, the metric size."""
    body, vehicle_name = vehicle
    frames = [scan.reference, *scan.scan]
    metric = {"available": False, "reason": why_not} if size is None else {
        "available": True, **size.to_dict(), "vehicle": vehicle_name,
        "vehicle_width_m": body.width_m, "vehicle_height_m": body.height_m}
    return {
        "source": opened.source.spec, "source_kind": opened.source.source_kind,
        "reference": scan.reference.name, "frames": [f.name for f in scan.scan],
        "frame_indices": [f.index for f in frames], "frame_times_s": [f.time_s for f in frames],
        "camera": camera_record(opened), "derotated": scan.derotated,
        "largest_pose_offset_s": scan.largest_offset_s, "notes": opened.notes + list(scan.notes),
        "metric": metric, **det.summary(),
    }


def _print_size(size, vehicle: tuple) -> None:
    body, name = vehicle
    verdict = (f"fits, {size.slack_m:.2f} m to spare on each side" if size.fits
               else f"does not fit ({-size.slack_m:.2f} m too narrow on each side)")
    console.print(escape(f"gap size: {size.width_m:.2f} m wide x {size.height_m:.2f} m high, wall at "
                         f"{size.depth_m:.2f} m; the {name} ({body.width_m:.2f} x {body.height_m:.2f} m) {verdict}"),
                  highlight=False)


def detect(
    sources: SourcesArgument = None,
    start: StartOption = None,
    start_time: StartTimeOption = None,
    frames: Annotated[Optional[int], typer.Option(
        help=f"Number of frames to read (default: all image files; {DEFAULT_RECORDING_FRAMES} of a video or bag).",
        show_default=False)] = None,
    step: StepOption = 1,
    topic: TopicOption = None,
    camera: CameraOption = None,
    ref_index: RefIndexOption = 0,
    hfov: HfovOption = None,
    uptilt: UptiltOption = DEFAULT_CAMERA_UPTILT_DEG,
    vehicle_size: VehicleSizeOption = None,
    margin: MarginOption = 0.0,
    preset: PresetOption = None,
    flow: Annotated[str, typer.Option(help="Optical flow backend.")] = DEFAULT_FLOW_METHOD,
    fallback_flow: FallbackFlowOption = DEFAULT_FALLBACK_FLOW,
    refine: Annotated[str, typer.Option(help="Boundary refinement: auto, layers, layers+grabcut, grabcut or none.")] = "auto",
    out_mask: Annotated[Optional[Path], typer.Option(help="Write O as an 8-bit PNG (255 inside).")] = None,
    out_json: Annotated[Optional[Path], typer.Option(help="Write contour, centroid, median, metric size, timings, parameters, notes.")] = None,
    out_xi: Annotated[Optional[Path], typer.Option(help="Write Ξ as a colour PNG.")] = None,
    out_overlay: Annotated[Optional[Path], typer.Option(help="Write the opening drawn on the reference frame.")] = None,
    rerun: RerunOption = None,
) -> None:
    """Detect the gap from the parallax in a scan (TS²P): images, a folder, a glob, a video or a bag.

    The reference is the first selected frame (or --ref-index); the others are
    the scan frames. With recorded odometry the scan is derotated with the
    recorded attitude and the gap is measured in metres from the recorded
    translations. Exits 0 when a gap is found, 3 when none is, 2 on bad input.
    """
    from gapflyt._shared.outputs import encode_png
    from gapflyt.perception.detect import detect_gap
    from gapflyt.viz.detection import overlay_opening, xi_to_color

    check_output_files(out_mask=out_mask, out_json=out_json, out_xi=out_xi, out_overlay=out_overlay)
    log = rerun_log(rerun, "gapflyt-detect")
    check_flow_name(flow)
    params = detection_params(preset, flow=flow, fallback_flow=fallback_name(fallback_flow),
                              refine=check_refine_name(refine))
    if not (margin >= 0):
        fail(f"--margin must be >= 0 metres, got {margin}")
    vehicle = parse_vehicle_size(vehicle_size)
    opened = open_frames(sources, start=start, start_time=start_time, frames=frames, step=step, topic=topic,
                         camera=camera, hfov=hfov, default_frames=DEFAULT_RECORDING_FRAMES)
    with exit_status_on_error():
        scan = _read_scan(opened, ref_index, uptilt)
        det = detect_gap(scan.reference.image, scan.scan_images, params)
    if log is not None:
        with log:
            log.scan_detection(scan.reference.image, scan.scan_images, det,
                               [f.time_s for f in (scan.reference, *scan.scan)])
            log.recorded_trajectory((scan.reference, *scan.scan))
    size, why_not = _measure(det, scan, vehicle[0], margin) if det.found else (None, "no gap found")
    print_notes(opened.notes + [n for n in scan.notes if det.found or not n.startswith("no metric size")])
    found = det.found
    # All or none; without a gap, a mask or overlay of an earlier run is removed, not left beside this JSON.
    write_outputs([
        (out_xi, lambda: encode_png(xi_to_color(det.xi))),
        (out_json, lambda: dumps(_detection_record(opened, scan, det, size, why_not, vehicle)).encode()),
        (out_mask, (lambda: encode_png(det.opening)) if found else None),
        (out_overlay, (lambda: encode_png(overlay_opening(scan.reference.image, det.opening, contour=det.contour)))
         if found else None),
    ])
    if not found:
        no_gap(f"no gap found: {det.reason}")
    cx, cy = det.centroid
    mx, my = det.median_point
    console.print(
        f"gap found: {det.area_px} px, centroid ({cx:.1f}, {cy:.1f}), median ({mx:.1f}, {my:.1f}), "
        f"confidence {det.confidence:.2f}, {det.timings_ms['total']:.1f} ms",
        highlight=False,
    )
    if size is not None:
        _print_size(size, vehicle)
    elif why_not != next((n for n in scan.notes if n.startswith("no metric size")), None):
        print_notes([why_not])


def scene(
    seed: Annotated[int, typer.Option(help="Seed of the random scene.")] = 0,
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("gapflyt-scene"),
    n_frames: ScanFramesOption = 4,
    width: ImageWidthOption = IMAGE_WIDTH_PX,
    height: ImageHeightOption = IMAGE_HEIGHT_PX,
    suite: Annotated[str, typer.Option(
        help="'default': a random scene of bench detect; 'shift': a trial of bench detect --suite shift, "
             "written in the labelled-scene format that bench dataset reads (--n-frames does not apply).")
    ] = "default",
) -> None:
    """Render a seeded random scene's scan: frames (PNG), G (PNG mask) and scene.json."""
    from gapflyt import sim
    from gapflyt.bench.detect import DetectionBenchConfig, render_trial_scan

    check_seed_option(seed)
    check_count_option(n_frames, "--n-frames", 1, MAX_SCAN_FRAMES)
    check_size_options(width, height)
    check_output_folder_option(out, "--out")
    if suite not in ("default", "shift"):
        fail(f"--suite must be default or shift, got {suite!r}")
    if suite == "shift":
        from gapflyt.bench.shift import export_shift_scene

        with exit_status_on_error():
            export_shift_scene(seed, out, width, height)
        console.print(escape(f"wrote shift trial {seed} (frames, gap masks, scene.json) to {out}"))
        return
    with exit_status_on_error():
        config = DetectionBenchConfig(image_width=width, image_height=height, n_frames=n_frames)
        scene_obj, frames, ref_index = render_trial_scan(seed, config)
        sim.write_scene_files(out, scene_obj, frames[0].camera, frames, [f.pose for f in frames], ref_index, seed)
    console.print(escape(f"wrote {len(frames)} frames, gt_mask.png and scene.json to {out} "
                         f"(reference: frame_{ref_index:02d}.png)"))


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
    frames, ref_index = sim.simulate_scan(scene_obj, n_frames=4, noise_sigma=2.0, seed=seed)
    ref = frames[ref_index]
    det = detect_gap(ref.image, [f.image for i, f in enumerate(frames) if i != ref_index])
    output_folder(out)
    save_png(out / "reference.png", ref.image)
    save_png(out / "xi.png", xi_to_color(det.xi))
    save_png(out / "inverse_flow.png", xi_to_color(det.depth_proxy))
    save_png(out / "overlay.png", overlay_detection(ref.image, ref.gap_mask, det.opening, contour=det.contour))
    score = score_detection(ref.gap_mask, det.opening)
    stats = aggregate([score])
    console.print(escape(f"1. detection on the default scene: {scene_obj.shape} gap, 4 scan frames, "
                         f"{ref.camera.width}x{ref.camera.height}"))
    console.print(
        f"found={det.found}  coverage={score.coverage:.3f}  DR={stats.dr:.2f}  AFN={score.false_negative:.3f}  "
        f"AFP={score.false_positive:.3f}  IoU={score.iou:.3f}  time={det.timings_ms['total']:.1f} ms",
        highlight=False,
    )
    console.print(escape(
        f"wrote {out / 'xi.png'} (Ξ), {out / 'inverse_flow.png'} (inverse stacked flow), "
        f"{out / 'overlay.png'} (green G∩O, yellow missed, red false)"
    ))
    if no_flight:
        return
    from gapflyt.cli.fly import fly_and_report
    from gapflyt.mission.config import MissionConfig
    from gapflyt.sim.flight import default_flight_scene

    console.print("2. the mission on the same gap: hover, scan, detect, servo, traverse")
    fly_and_report(default_flight_scene(), MissionConfig(), seed, out)
