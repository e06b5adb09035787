"""``gapflyt detect``, ``gapflyt scene`` and ``gapflyt demo``: TS²P on image files and rendered scenes."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer
from rich.markup import escape

from gapflyt._shared.jsonio import write_json
from gapflyt.cli._common import (
    ImageHeightOption,
    ImageWidthOption,
    console,
    exit_status_on_error,
    fail,
    no_gap,
    output_folder,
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
from gapflyt.errors import InvalidInputError
from gapflyt.flow.backends import DEFAULT_FLOW_METHOD
from gapflyt.perception.detect import DEFAULT_FALLBACK_FLOW

__all__ = ["detect", "scene", "demo"]


def _read_frames(reference: Path, frames: list[Path]) -> tuple[np.ndarray, list[np.ndarray]]:
    """The reference and scan images; InvalidInputError naming every size when they differ."""
    from gapflyt._shared.imagefiles import read_image

    ref_img = read_image(reference)
    frame_imgs = [read_image(p) for p in frames]
    names = [str(reference)] + [str(p) for p in frames]
    shapes = {img.shape[:2] for img in [ref_img, *frame_imgs]}
    if len(shapes) > 1:
        sizes = ", ".join(f"{n}: {i.shape[0]}x{i.shape[1]}" for n, i in zip(names, [ref_img, *frame_imgs]))
        raise InvalidInputError(f"frame sizes differ ({sizes})")
    return ref_img, frame_imgs


def detect(
    reference: Annotated[Path, typer.Argument(help="Reference frame (the whole gap in view).", show_default=False)],
    frames: Annotated[Optional[list[Path]], typer.Argument(help="One or more scan frames.", show_default=False)] = None,
    preset: PresetOption = None,
    flow: Annotated[str, typer.Option(help="Optical flow backend.")] = DEFAULT_FLOW_METHOD,
    fallback_flow: FallbackFlowOption = DEFAULT_FALLBACK_FLOW,
    refine: Annotated[str, typer.Option(help="Boundary refinement: auto, layers, layers+grabcut, grabcut or none.")] = "auto",
    out_mask: Annotated[Optional[Path], typer.Option(help="Write O as an 8-bit PNG (255 inside).")] = None,
    out_json: Annotated[Optional[Path], typer.Option(help="Write contour, centroid, median, timings, parameters.")] = None,
    out_xi: Annotated[Optional[Path], typer.Option(help="Write Ξ as a colour PNG.")] = None,
    out_overlay: Annotated[Optional[Path], typer.Option(help="Write the opening drawn on the reference frame.")] = None,
) -> None:
    """Detect the gap in REFERENCE from the parallax to FRAME [FRAME ...] (TS²P)."""
    from gapflyt._shared.imagefiles import write_mask_png
    from gapflyt.perception.detect import detect_gap
    from gapflyt.viz.detection import overlay_opening, save_png, xi_to_color

    check_flow_name(flow)
    params = detection_params(preset, flow=flow, fallback_flow=fallback_name(fallback_flow),
                              refine=check_refine_name(refine))
    frames = frames or []
    if not frames:
        fail("fewer than two images: give the reference frame and at least one scan frame")
    with exit_status_on_error():
        ref_img, frame_imgs = _read_frames(reference, frames)
        det = detect_gap(ref_img, frame_imgs, params)
    if out_xi:
        save_png(out_xi, xi_to_color(det.xi))
    if out_json:
        write_json(out_json, {"reference": str(reference), "frames": [str(p) for p in frames], **det.summary()})
    if not det.found:
        no_gap(f"no gap found: {det.reason}")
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


def scene(
    seed: Annotated[int, typer.Option(help="Seed of the random scene.")] = 0,
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("gapflyt-scene"),
    n_frames: ScanFramesOption = 4,
    width: ImageWidthOption = IMAGE_WIDTH_PX,
    height: ImageHeightOption = IMAGE_HEIGHT_PX,
) -> None:
    """Render a seeded random scene's scan: frames (PNG), G (PNG mask) and scene.json."""
    from gapflyt import sim
    from gapflyt.bench.detect import DetectionBenchConfig, render_trial_scan

    if n_frames < 1:
        fail(f"--n-frames must be at least 1, got {n_frames}")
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
