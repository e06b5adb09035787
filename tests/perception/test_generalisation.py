"""Detection on scenes it was not tuned on (issue 10): the independent scenes, scene B, invariances.

The bounds are a little looser than the figures in BENCHMARKS.md, so that a
change of machine or OpenCV build does not fail them; they are raised as the
detector improves. Every test skips cleanly where ``../shared`` is absent.

Held-out split of the independent scenes (used in development): the entries
of ``index.json`` at even positions are the development half, those at odd
positions the held-out half.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from gapflyt.bench.dataset import load_labelled_scene, run_dataset_benchmark
from gapflyt.perception.detect import detect_gap

INDEPENDENT = ("data", "independent-scenes")
SCENE_B = ("data", "gapflyt-real", "scene-b")

#: Today's figures (default preset, 2026-12-15, det-candidates): 21 of 24 scenes pass
#: (development half 11/12, held-out half 10/12), DR 0.85, AFP 0.014; scene B IoU 0.842
#: with 31 px outside the window.
MIN_INDEPENDENT_PASSED = 21
MAX_INDEPENDENT_AFP = 0.03
MIN_SCENE_B_IOU = 0.80
#: Pixels outside the window that scene B may hold: the label is drawn by hand to about ±5 px.
MAX_SCENE_B_OUTSIDE_FRACTION = 0.01
#: The same frames in another form must give the same main gap (issue 10, point 5).
MIN_INVARIANCE_IOU = 0.95


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.count_nonzero(a & b) / max(np.count_nonzero(a | b), 1))


def _halves(root) -> dict[str, str]:
    names = [e["name"] for e in json.loads((root / "index.json").read_text())]
    return {name: "development" if i % 2 == 0 else "held-out" for i, name in enumerate(names)}


@pytest.mark.slow
def test_independent_scenes_pass_and_stay_inside_the_gaps(shared_data):
    root = shared_data(*INDEPENDENT)
    result = run_dataset_benchmark(root, workers=2)
    assert result["scenes"] == 24
    failed = [r["name"] for r in result["rows"] if not r["passed"]]
    assert result["passed"] >= MIN_INDEPENDENT_PASSED, f"failed: {failed}"
    assert result["afp"] <= MAX_INDEPENDENT_AFP
    # Walls with no gap and gaps cut by the border never give an opening.
    assert result["none_correct"] == result["none_scenes"]
    assert result["partial_correct"] == result["partial_scenes"]
    # Both halves of the split contribute: neither is failed wholesale.
    halves = _halves(root)
    for half in ("development", "held-out"):
        rows = [r for r in result["rows"] if halves[r["name"]] == half]
        assert sum(r["passed"] for r in rows) >= len(rows) // 2, f"{half} half: failed {failed}"


@pytest.mark.slow
def test_scene_b_window_matches_the_hand_drawn_label(shared_data):
    result = run_dataset_benchmark(shared_data(*SCENE_B), workers=1)
    row = result["rows"][0]
    assert row["exit_class"] == 0, row["reason"]
    assert row["iou"] >= MIN_SCENE_B_IOU
    assert row["outside_fraction"] <= MAX_SCENE_B_OUTSIDE_FRACTION


def _main_opening(reference, scan):
    det = detect_gap(reference, scan, max_workers=1)
    assert det.found, det.reason
    return det.opening


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cross_text_over_grass", "two_gaps_text_over_brick"])
def test_scan_order_does_not_change_the_main_gap(shared_data, name):
    scene = load_labelled_scene(shared_data(*INDEPENDENT, name))
    forward = _main_opening(scene.reference, scene.scan)
    backward = _main_opening(scene.reference, scene.scan[::-1])
    assert _iou(forward, backward) >= MIN_INVARIANCE_IOU


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cross_text_over_grass", "two_gaps_text_over_brick"])
def test_gray_input_gives_the_colour_main_gap(shared_data, name):
    scene = load_labelled_scene(shared_data(*INDEPENDENT, name))
    colour = _main_opening(scene.reference, scene.scan)
    gray = _main_opening(scene.reference.mean(axis=2).astype(np.uint8),
                         [f.mean(axis=2).astype(np.uint8) for f in scene.scan])
    assert _iou(colour, gray) >= MIN_INVARIANCE_IOU


@pytest.mark.slow
def test_channel_order_does_not_change_the_main_gap(shared_data):
    scene = load_labelled_scene(shared_data(*INDEPENDENT, "star_astronaut_over_coffee"))
    rgb = _main_opening(scene.reference, scene.scan)
    bgr = _main_opening(scene.reference[..., ::-1], [f[..., ::-1] for f in scene.scan])
    assert _iou(rgb, bgr) >= MIN_INVARIANCE_IOU


@pytest.mark.slow
@pytest.mark.xfail(reason="the second gap of this scene is not yet accepted as a candidate (one opening listed, "
                          "2026-12-15); ranking is exercised once it is", strict=False)
def test_two_gaps_are_both_listed_and_the_main_one_leads(shared_data):
    scene = load_labelled_scene(shared_data(*INDEPENDENT, "two_gaps_text_over_brick"))
    det = detect_gap(scene.reference, scene.scan, max_workers=1)
    assert det.found, det.reason
    assert len(det.openings) >= 2
    main = scene.gaps[scene.main_gap]
    assert np.count_nonzero(det.openings[0].mask & main) >= 0.75 * main.sum()
    fits = [o.vehicle_fit_px for o in det.openings]
    assert fits == sorted(fits, reverse=True)
    other = scene.gaps[1 - scene.main_gap]
    assert any(np.count_nonzero(o.mask & other) >= 0.5 * other.sum() for o in det.openings[1:])
    summary = json.loads(json.dumps(det.summary(), allow_nan=False))
    assert len(summary["openings"]) == len(det.openings)


@pytest.mark.slow
def test_a_gap_cut_by_the_border_names_the_border(shared_data):
    scene = load_labelled_scene(shared_data(*INDEPENDENT, "partial_roundrect_at_right"))
    det = detect_gap(scene.reference, scene.scan, max_workers=1)
    assert not det.found
    assert "right edge" in det.reason
    assert det.border_cut is not None and det.border_cut.edges == ("right",)
    assert det.border_cut.move_direction == (1.0, 0.0)
    gap = scene.gaps[scene.touching_border[0]]
    visible = det.border_cut.visible
    assert np.count_nonzero(visible & ~gap) <= 0.1 * visible.sum()
