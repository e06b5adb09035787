"""The ``shift`` detection benchmark: scans under settings the detector was never tuned on.

Each trial renders :func:`gapflyt.sim.shift.render_shift_scan` of its seed
(held-out textures, low-signal backgrounds, N = 1..8 with the reference
first, last or in the middle, 250–450 px focal lengths, drift, rotation,
gray/JPEG/exposure/blur/noise, several gaps, border-cut gaps, walls without
a gap), runs TS²P as ``gapflyt detect`` would and judges it with the rules
of the labelled-scene benchmark (:func:`gapflyt.bench.dataset.score_scene`):
``gap`` trials by coverage of the main gap and pixels outside every gap,
``none`` trials by the "no gap" answer, ``partial`` trials by "no gap" or
an opening inside the gap that the border cuts. DR, AFN and AFP are over
the ``gap`` trials.

Tune on the seeds :data:`~gapflyt.sim.shift.SHIFT_TUNING_SEEDS` (0–149);
report :data:`~gapflyt.sim.shift.SHIFT_REPORT_SEEDS` (1000–1149).
:func:`export_shift_scene` writes a trial in the labelled-scene format, so
``gapflyt bench dataset`` can score an exported suite.
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from gapflyt._shared.validation import check_instance, check_integer
from gapflyt.bench.dataset import LabelledScene, detect_exit_class, score_scene, summarise, write_labelled_scene
from gapflyt.bench.detect import method_label
from gapflyt.bench.executor import run_trials, seed_list
from gapflyt.bench.record import machine_record
from gapflyt.constants import IMAGE_HEIGHT_PX, IMAGE_WIDTH_PX
from gapflyt.perception.detect import DetectionParams
from gapflyt.sim.shift import (
    SHIFT_REPORT_SEEDS,
    SHIFT_TUNING_SEEDS,
    ShiftScan,
    render_shift_scan,
    shift_suite_record,
)

__all__ = ["SUITE_NAME", "ShiftBenchConfig", "export_shift_scene", "run_shift_benchmark", "shift_labelled_scene",
           "shift_trial"]

#: Name of the suite in ``gapflyt bench detect --suite``.
SUITE_NAME = "shift"


@dataclass(frozen=True)
class ShiftBenchConfig:
    """What a shift trial depends on besides its seed.

    Attributes
    ----------
    detection : DetectionParams
    image_height, image_width : int
        Rendered frame size, pixels (the scene is the same at every size).
    """

    detection: DetectionParams = field(default_factory=DetectionParams)
    image_height: int = IMAGE_HEIGHT_PX
    image_width: int = IMAGE_WIDTH_PX

    def __post_init__(self):
        check_instance(self.detection, "detection", DetectionParams)
        check_integer(self.image_height, "image_height", minimum=1)
        check_integer(self.image_width, "image_width", minimum=1)

    def describe(self) -> dict:
        return {**asdict(self), "suite": shift_suite_record()}


def _describe(scan: ShiftScan) -> str:
    s = scan.settings
    parts = [f"{s.expect}: {'+'.join(s.shapes) or 'no gap'} in {s.foreground_texture} over {s.background_texture}",
             f"N={s.n_frames} ref {s.reference}", f"f={s.focal_px:.0f}px"]
    parts += [label for label, on in (("gray", s.gray), (f"jpeg{s.jpeg_quality}", s.jpeg_quality),
                                      ("drift", s.drift), ("rotation", s.rotation_deg),
                                      ("exposure", s.exposure_change), ("blur", s.blur_sigma)) if on]
    return ", ".join(parts)


def shift_labelled_scene(scan: ShiftScan) -> LabelledScene:
    """The trial as a labelled scene (in memory), as :func:`gapflyt.bench.dataset.load_labelled_scene` gives."""
    return LabelledScene(
        name=f"shift-{scan.settings.seed}", path=Path(f"shift-{scan.settings.seed}"), expect=scan.expect,
        reference=scan.reference, scan=scan.others, gaps=list(scan.gaps), main_gap=scan.main_gap,
        touching_border=scan.touching_border, what=_describe(scan), metadata=scan.settings.to_dict(),
    )


def shift_trial(seed: int, config: ShiftBenchConfig) -> dict:
    """Render, detect and judge shift trial `seed`; JSON-ready row of :class:`~gapflyt.bench.dataset.SceneScore`.

    Besides the score's keys the row holds ``seed``, ``shape``, ``what``,
    ``settings`` (every drawn setting), ``timings_ms`` and ``found``.
    """
    scan = render_shift_scan(seed, config.image_width, config.image_height)
    scene = shift_labelled_scene(scan)
    opening, exit_class, reason, ms = detect_exit_class(scan.reference, scan.others, config.detection,
                                                        max_workers=2)
    row = score_scene(scene, opening, exit_class, reason=reason, ms=ms).row()
    row.update(seed=seed, shape=scan.scene.shape, what=scene.what, found=opening is not None,
               settings=scan.settings.to_dict(), timings_ms={"total": ms})
    return row


def run_shift_benchmark(trials: int = len(SHIFT_REPORT_SEEDS), first_seed: int = SHIFT_REPORT_SEEDS.start,
                        config: ShiftBenchConfig | None = None, workers: int = 1, on_result=None,
                        executor: str | None = None) -> dict:
    """Run the shift suite; the JSON object of ``gapflyt bench detect --suite shift``.

    Keys: those of :func:`gapflyt.bench.detect.run_detection_benchmark`
    (``method``, ``trials``, ``seeds``, ``median_ms``, ``dr``, ``afn``,
    ``afp``, ``mean_iou``, ``workers``, ``image_size``, ``config``,
    ``machine``, ``per_trial``), with DR, AFN, AFP and mean IoU over the
    ``gap`` trials, plus ``suite``, ``split`` and the totals of
    :func:`gapflyt.bench.dataset.summarise` (``passed``, ``gap_scenes``,
    ``none_scenes``, ``none_correct``, ``partial_scenes``, ``partial_correct``).
    """
    config = config or ShiftBenchConfig()
    check_instance(config, "config", ShiftBenchConfig)
    seeds = seed_list(first_seed, trials)
    rows = run_trials(functools.partial(shift_trial, config=config), seeds, workers=workers, on_result=on_result,
                      executor=executor)
    totals = summarise(rows)
    ious = [r["iou"] for r in rows if r["expect"] == "gap"]
    d = config.detection
    split = ("report" if set(seeds) <= set(SHIFT_REPORT_SEEDS) else
             "tuning" if set(seeds) <= set(SHIFT_TUNING_SEEDS) else "mixed")
    return {
        # The suite in the label, so that tables of several results tell it from the default benchmark.
        "method": f"{method_label(d.flow, d.refine, d.fallback_flow)} [{SUITE_NAME} suite, {split} seeds]",
        "suite": SUITE_NAME, "split": split, "trials": trials, "seeds": seeds,
        "median_ms": totals.pop("median_ms"),
        "dr": totals.pop("dr"), "afn": totals.pop("afn"), "afp": totals.pop("afp"),
        "mean_iou": float(np.mean(ious)) if ious else None,
        **totals,
        "workers": workers, "image_size": [config.image_height, config.image_width],
        "config": config.describe(), "machine": machine_record(), "per_trial": rows,
    }


def export_shift_scene(seed: int, folder, width: int = IMAGE_WIDTH_PX, height: int = IMAGE_HEIGHT_PX) -> Path:
    """Write shift trial `seed` in the labelled-scene format (frames, gap masks, ``scene.json``).

    ``scene.json`` carries the camera, the drawn settings (under ``shift``)
    and what the trial is; the reference frame is written first.
    """
    scan = render_shift_scan(seed, width, height)
    scene = shift_labelled_scene(scan)
    extra = {"camera": scan.camera.to_dict(), "shift": scan.settings.to_dict(), "seed": int(seed),
             "depths_m": [scan.settings.z_foreground_m, scan.settings.z_background_m],
             "camera_positions_m": [p.position.tolist() for p in scan.poses],
             "reference_scan_index": scan.ref_index}
    return write_labelled_scene(folder, scene.reference, scene.scan, scene.gaps, expect=scene.expect,
                                main_gap=scene.main_gap, touching_border=scene.touching_border, name=scene.name,
                                what=scene.what, extra=extra)
