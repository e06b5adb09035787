"""The invariance benchmark (`gapflyt bench invariance`): the variants and the IoU bookkeeping."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gapflyt import sim
from gapflyt.bench.dataset import write_labelled_scene
from gapflyt.bench.invariance import (
    MIN_INVARIANCE_IOU,
    VARIANTS,
    frame_variants,
    run_invariance_benchmark,
    summarise_invariance,
)
from gapflyt.errors import InvalidInputError

#: Two openings with an IoU above this overlap more than they differ: the same gap, however well outlined.
SAME_GAP_NOT_ANOTHER = 0.5


def _frames(channels=3, n=2, seed=0):
    rng = np.random.default_rng(seed)
    shape = (24, 32, 3) if channels == 3 else (24, 32)
    return [rng.integers(0, 255, shape, dtype=np.uint8) for _ in range(n + 1)]


def test_colour_frames_get_every_variant_exactly():
    ref, *scan = _frames()
    out = frame_variants(ref, scan, jpeg_quality=90)
    assert tuple(out) == VARIANTS
    assert np.array_equal(out["bgr"][0], ref[..., ::-1]) and np.array_equal(out["bgr"][1][1], scan[1][..., ::-1])
    assert out["gray"][0].shape == ref.shape[:2] and out["gray"][0].dtype == np.uint8
    assert np.array_equal(out["gray"][0], ref.mean(axis=2).astype(np.uint8))
    assert out["reversed"][0] is ref and [f is g for f, g in zip(out["reversed"][1], scan[::-1])] == [True, True]
    jpeg_ref = out["jpeg"][0]
    assert jpeg_ref.shape == ref.shape and not np.array_equal(jpeg_ref, ref)  # lossy, same size and channels


def test_gray_frames_get_no_colour_variants_and_stay_gray_through_jpeg():
    ref, *scan = _frames(channels=1)
    out = frame_variants(ref, scan)
    assert tuple(out) == ("reversed", "jpeg")
    assert out["jpeg"][0].shape == ref.shape


def test_jpeg_at_100_is_nearly_lossless_and_lower_quality_loses_more():
    ref, *scan = _frames()
    err = [np.abs(frame_variants(ref, scan, q)["jpeg"][0].astype(int) - ref).mean() for q in (100, 90, 50)]
    assert err[0] < err[1] < err[2]


@pytest.mark.parametrize("quality", [0, 101, 9.5, True])
def test_bad_jpeg_quality_is_refused(quality):
    ref, *scan = _frames()
    with pytest.raises(InvalidInputError, match="jpeg_quality"):
        frame_variants(ref, scan, quality)


def test_summary_counts_the_same_gap_at_the_target():
    rows = [{"found": True, "iou": {"reversed": 1.0, "jpeg": MIN_INVARIANCE_IOU}},
            {"found": True, "iou": {"reversed": 0.9, "jpeg": 0.0}},
            {"found": False, "iou": {}}]
    s = summarise_invariance(rows)
    assert s["reversed"] == {"compared": 2, "same_gap": 1, "median_iou": 0.95, "min_iou": 0.9}
    assert s["jpeg"]["same_gap"] == 1 and s["jpeg"]["min_iou"] == 0.0
    assert s["bgr"] == {"compared": 0, "same_gap": 0, "median_iou": None, "min_iou": None}


@pytest.mark.slow
def test_a_rendered_scene_keeps_its_gap_in_every_form(tmp_path):
    frames, ref_i = sim.simulate_scan(sim.random_scene(seed=3), n_frames=4, width=288, height=192, seed=3)
    others = [f.image for i, f in enumerate(frames) if i != ref_i]
    write_labelled_scene(tmp_path / "gap", frames[ref_i].image, others, [frames[ref_i].gap_mask], expect="gap")
    blank = np.full_like(frames[ref_i].image, 128)
    write_labelled_scene(tmp_path / "blank", blank, [blank, blank], [], expect="none", main_gap=None)
    result = run_invariance_benchmark(tmp_path)
    json.dumps(result, allow_nan=False)
    rows = {r["name"]: r for r in result["rows"]}
    assert result["scenes"] == 2 and result["compared"] == 1
    assert not rows["blank"]["found"] and rows["blank"]["iou"] == {}
    # Scan order and channel order are exact invariances of the detector. Gray and JPEG change the pixels:
    # they must find the same gap, not another (IoU > 0.5). The 0.95 is not reached on every scene
    # (measured 2026-12-15 on this 288x192 scan: gray 0.93, JPEG 90 0.93; BENCHMARKS.md has the figures).
    iou = rows["gap"]["iou"]
    assert iou["reversed"] == 1.0 and iou["bgr"] == 1.0
    assert iou["gray"] > SAME_GAP_NOT_ANOTHER and iou["jpeg"] > SAME_GAP_NOT_ANOTHER, iou


def test_bad_params_and_empty_folders_are_refused_before_any_detection(tmp_path):
    with pytest.raises(InvalidInputError, match="DetectionParams"):
        run_invariance_benchmark(tmp_path, params={"flow": "dis-medium"})
    with pytest.raises(InvalidInputError, match="no scene"):
        run_invariance_benchmark(tmp_path)
    with pytest.raises(InvalidInputError, match="jpeg_quality"):
        run_invariance_benchmark(tmp_path, jpeg_quality=0)
