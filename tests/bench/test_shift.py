"""The shift benchmark: trials judged by the labelled-scene rules, totals, and exported scenes."""

from __future__ import annotations

import numpy as np
import pytest

from gapflyt.bench.dataset import EXIT_NO_GAP, load_labelled_scene, score_scene
from gapflyt.bench.shift import ShiftBenchConfig, export_shift_scene, run_shift_benchmark, shift_labelled_scene
from gapflyt.errors import InvalidInputError
from gapflyt.sim.shift import render_shift_scan

SMALL = ShiftBenchConfig(image_height=96, image_width=144)
# Tuning seeds: a no-gap wall, a wall with one gap, a cut gap, three gaps.
NO_GAP, ONE_GAP, PARTIAL, SEVERAL_GAPS = 3, 2, 25, 24


@pytest.mark.slow
def test_benchmark_keys_and_totals_follow_the_rows():
    result = run_shift_benchmark(trials=2, first_seed=NO_GAP - 1, config=SMALL)
    for key in ("method", "trials", "seeds", "median_ms", "dr", "afn", "afp", "mean_iou", "workers", "image_size",
                "config", "machine", "per_trial", "none_correct", "partial_correct", "passed"):
        assert key in result, key
    assert result["suite"] == "shift" and result["split"] == "tuning" and result["seeds"] == [2, 3]
    rows = result["per_trial"]
    assert [r["expect"] for r in rows] == ["gap", "none"]
    assert result["none_correct"] == int(rows[1]["exit_class"] == EXIT_NO_GAP)
    assert result["passed"] == sum(r["passed"] for r in rows)
    assert result["dr"] == float(rows[0]["coverage"] is not None and rows[0]["exit_class"] == 0
                                 and rows[0]["coverage"] >= 0.75)
    assert rows[0]["settings"]["seed"] == 2 and rows[0]["settings"]["n_frames"] >= 1


@pytest.mark.slow
def test_partial_trial_is_judged_by_the_cut_gap():
    scene = shift_labelled_scene(render_shift_scan(PARTIAL, 144, 96))
    assert scene.expect == "partial" and scene.touching_border == (scene.main_gap,)
    cut = scene.gaps[scene.main_gap]
    assert score_scene(scene, None, EXIT_NO_GAP).passed
    assert score_scene(scene, cut, 0).passed
    wall = ~cut
    assert not score_scene(scene, wall, 0).passed


@pytest.mark.slow
def test_exported_scene_reads_back_as_a_labelled_scene(tmp_path):
    folder = export_shift_scene(SEVERAL_GAPS, tmp_path / "s", 144, 96)
    back = load_labelled_scene(folder)
    scan = render_shift_scan(SEVERAL_GAPS, 144, 96)
    assert back.expect == "gap" and len(back.gaps) == 3 and back.main_gap == scan.main_gap
    assert np.array_equal(back.reference, scan.reference)
    assert all(np.array_equal(a, b) for a, b in zip(back.gaps, scan.gaps))
    assert back.metadata["shift"]["seed"] == SEVERAL_GAPS


def test_config_is_checked():
    with pytest.raises(InvalidInputError, match="detection"):
        ShiftBenchConfig(detection="default")
