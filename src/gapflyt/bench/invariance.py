"""Does the main gap stay the same when the same frames come in another form? (issue 10, point 5)

For every labelled scene whose frames, as given, give a gap, detection runs
again on the same frames

- with the colour channels swapped (RGB read as BGR; a gray scene is left out),
- as gray (the mean of the channels; a gray scene is left out),
- with the scan frames in reverse order,
- after a JPEG round trip at a given quality (90 by default, the lowest the
  issue asks for),

and the main opening of each variant is compared with the original's by IoU
(a variant that finds nothing scores 0). The target is IoU >= 0.95
(:data:`MIN_INVARIANCE_IOU`). A scene whose original finds no gap has
nothing to compare and is listed without variants.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import numpy as np

from gapflyt._shared.limits import check_count
from gapflyt.bench.dataset import checked_scenes, detect_exit_class, load_labelled_scene, run_scene_trials
from gapflyt.perception.params import DetectionParams
from gapflyt.sources.imagemsg import decode_compressed_image, encode_compressed_image

__all__ = ["MIN_INVARIANCE_IOU", "VARIANTS", "frame_variants", "run_invariance_benchmark", "summarise_invariance"]

#: IoU between the main openings of two forms of the same frames at or above which they are "the same gap".
MIN_INVARIANCE_IOU = 0.95

#: The variants, in report order.
VARIANTS = ("bgr", "gray", "reversed", "jpeg")

#: Lowest JPEG quality the invariance is asked for.
DEFAULT_JPEG_QUALITY = 90


def _jpeg_round_trip(image: np.ndarray, quality: int) -> np.ndarray:
    return decode_compressed_image("jpeg", encode_compressed_image(image, "jpeg", quality))


def _gray(image: np.ndarray) -> np.ndarray:
    return image if image.ndim == 2 else image.mean(axis=2).astype(np.uint8)


def frame_variants(reference: np.ndarray, scan: Sequence[np.ndarray], jpeg_quality: int = DEFAULT_JPEG_QUALITY
                   ) -> dict[str, tuple[np.ndarray, list[np.ndarray]]]:
    """The same frames in each applicable form of :data:`VARIANTS`.

    Parameters
    ----------
    reference : ndarray of uint8, shape (H, W) or (H, W, 3)
    scan : sequence of ndarray of uint8
        The other frames, as `reference`.
    jpeg_quality : int
        Quality of the JPEG round trip, 1–100.

    Returns
    -------
    dict
        Variant name to (reference, scan frames). Gray frames get no ``bgr``
        and no ``gray`` variant (they would be the frames themselves).
    """
    check_count(jpeg_quality, "jpeg_quality", 1, 100)
    scan = list(scan)
    out = {}
    if reference.ndim == 3:
        out["bgr"] = (reference[..., ::-1], [f[..., ::-1] for f in scan])
        out["gray"] = (_gray(reference), [_gray(f) for f in scan])
    out["reversed"] = (reference, scan[::-1])
    out["jpeg"] = (_jpeg_round_trip(reference, jpeg_quality), [_jpeg_round_trip(f, jpeg_quality) for f in scan])
    return {name: out[name] for name in VARIANTS if name in out}


def _iou(a: np.ndarray | None, b: np.ndarray) -> float:
    if a is None:
        return 0.0
    union = np.count_nonzero(a | b)
    return float(np.count_nonzero(a & b) / union) if union else 0.0


def _scene_trial(index: int, *, folders: tuple, params: DetectionParams, jpeg_quality: int) -> dict:
    scene = load_labelled_scene(folders[index])
    original, _, reason, _ = detect_exit_class(scene.reference, scene.scan, params)
    row = {"name": scene.name, "expect": scene.expect, "found": original is not None, "reason": reason, "iou": {}}
    if original is None:
        return row
    for name, (reference, scan) in frame_variants(scene.reference, scene.scan, jpeg_quality).items():
        opening, _, _, _ = detect_exit_class(reference, scan, params)
        row["iou"][name] = round(_iou(opening, original), 4)
    return row


def summarise_invariance(rows: Sequence[dict]) -> dict:
    """Per variant: scenes compared, how many reach :data:`MIN_INVARIANCE_IOU`, the median and lowest IoU."""
    out = {}
    for name in VARIANTS:
        values = [r["iou"][name] for r in rows if name in r["iou"]]
        out[name] = {
            "compared": len(values),
            "same_gap": sum(v >= MIN_INVARIANCE_IOU for v in values),
            "median_iou": float(np.median(values)) if values else None,
            "min_iou": float(min(values)) if values else None,
        }
    return out


def run_invariance_benchmark(root, params: DetectionParams | None = None, *, jpeg_quality: int = DEFAULT_JPEG_QUALITY,
                             workers: int = 1, on_result: Callable[[dict], None] | None = None) -> dict:
    """Detect every scene of `root` as given and in each variant; IoU of each variant's main gap with the original's.

    Parameters
    ----------
    root : path
        A folder of labelled scenes (the format of ``gapflyt bench dataset``), or one scene folder.
    params : DetectionParams, optional
        Detection parameters (default: the default preset).
    jpeg_quality : int
        Quality of the JPEG variant, 1–100.
    workers : int
        Parallel worker processes.
    on_result : callable, optional
        Called with each scene's row as it arrives.

    Returns
    -------
    dict
        ``scenes``, ``compared`` (scenes with a gap in the original), ``min_iou`` (the target),
        ``variants`` (:func:`summarise_invariance`), ``rows`` (name, expect, found, reason and the
        IoU of each variant), ``jpeg_quality``, ``dataset``, ``params`` and ``machine``.
    """
    check_count(jpeg_quality, "jpeg_quality", 1, 100)
    params, folders = checked_scenes(root, params)
    trial = functools.partial(_scene_trial, folders=folders, params=params, jpeg_quality=int(jpeg_quality))

    def totals(rows: list[dict]) -> dict:
        return {"scenes": len(rows), "compared": sum(r["found"] for r in rows), "min_iou": MIN_INVARIANCE_IOU,
                "variants": summarise_invariance(rows), "jpeg_quality": int(jpeg_quality)}

    return run_scene_trials(trial, root, folders, params, totals, workers=workers, on_result=on_result)
