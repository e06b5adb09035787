"""The labelled-scene scorer (`gapflyt bench dataset`) on tiny folders written here, with known masks."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gapflyt import sim
from gapflyt.bench.dataset import (
    EXIT_BAD_INPUT,
    EXIT_FOUND,
    EXIT_NO_GAP,
    list_scenes,
    load_labelled_scene,
    run_dataset_benchmark,
    score_scene,
    summarise,
    write_labelled_scene,
)
from gapflyt.errors import InvalidInputError
from gapflyt.perception.detect import DETECTION_PRESETS

H, W = 60, 80


def _box(y0, y1, x0, x1):
    m = np.zeros((H, W), bool)
    m[y0:y1, x0:x1] = True
    return m


def _frames(n=2):
    rng = np.random.default_rng(0)
    return [rng.integers(0, 255, (H, W, 3), dtype=np.uint8) for _ in range(n + 1)]


@pytest.fixture
def two_gap_scene(tmp_path):
    ref, *scan = _frames()
    gaps = [_box(10, 40, 10, 40), _box(20, 30, 55, 70)]  # main (30×30) and a small one
    folder = write_labelled_scene(tmp_path / "two", ref, scan, gaps, expect="gap", main_gap=0)
    return load_labelled_scene(folder)


def test_round_trip_of_the_format(two_gap_scene):
    s = two_gap_scene
    assert s.expect == "gap" and s.main_gap == 0 and len(s.scan) == 2 and len(s.gaps) == 2
    assert s.gaps[0].sum() == 900 and s.gaps[1].sum() == 150


def test_coverage_and_outside_pixels_are_exact(two_gap_scene):
    opening = _box(10, 40, 10, 34) | _box(20, 30, 55, 70) | _box(50, 52, 0, 10)
    score = score_scene(two_gap_scene, opening, EXIT_FOUND)
    assert score.coverage == pytest.approx(720 / 900)
    # The second gap is not a false positive; the 2×10 strip on the wall is.
    assert score.outside_px == 20
    assert score.outside_fraction == pytest.approx(20 / 900)
    assert score.iou == pytest.approx(720 / (900 + 150 + 20))
    assert score.passed


def test_a_gap_scene_fails_on_the_wrong_gap_or_too_much_wall(two_gap_scene):
    assert not score_scene(two_gap_scene, _box(20, 30, 55, 70), EXIT_FOUND).passed
    wall = _box(0, 60, 0, 80) & ~two_gap_scene.gaps[0] & ~two_gap_scene.gaps[1]
    assert not score_scene(two_gap_scene, two_gap_scene.gaps[0] | wall, EXIT_FOUND).passed
    assert not score_scene(two_gap_scene, None, EXIT_NO_GAP).passed


def test_none_and_partial_rules(tmp_path):
    ref, *scan = _frames()
    none = load_labelled_scene(write_labelled_scene(tmp_path / "none", ref, scan, [], expect="none", main_gap=None))
    assert score_scene(none, None, EXIT_NO_GAP).passed
    assert not score_scene(none, _box(0, 5, 0, 5), EXIT_FOUND).passed
    assert not score_scene(none, None, EXIT_BAD_INPUT).passed
    edge = _box(10, 40, 60, 80)
    partial = load_labelled_scene(write_labelled_scene(tmp_path / "part", ref, scan, [edge], expect="partial",
                                                       touching_border=[0]))
    assert score_scene(partial, None, EXIT_NO_GAP).passed
    assert score_scene(partial, _box(15, 35, 65, 80), EXIT_FOUND).passed  # only the visible part
    assert not score_scene(partial, _box(15, 35, 20, 80), EXIT_FOUND).passed  # runs onto the wall


def test_summary_counts_and_paper_rates():
    rows = [
        {"expect": "gap", "exit_class": 0, "coverage": 0.9, "outside_fraction": 0.02, "passed": True, "ms": 1.0},
        {"expect": "gap", "exit_class": 0, "coverage": 0.5, "outside_fraction": 0.0, "passed": False, "ms": 3.0},
        {"expect": "none", "exit_class": 3, "coverage": None, "outside_fraction": None, "passed": True, "ms": 2.0},
        {"expect": "partial", "exit_class": 0, "coverage": 0.1, "outside_fraction": 0.5, "passed": False, "ms": 2},
    ]
    s = summarise(rows)
    assert (s["scenes"], s["passed"], s["none_correct"], s["partial_correct"]) == (4, 2, 1, 0)
    assert s["dr"] == 0.5 and s["afn"] == pytest.approx(0.1) and s["afp"] == pytest.approx(0.02)


def test_index_order_and_bad_folders(tmp_path):
    ref, *scan = _frames()
    for name in ("b", "a"):
        write_labelled_scene(tmp_path / name, ref, scan, [_box(10, 40, 10, 40)], expect="gap")
    (tmp_path / "index.json").write_text(json.dumps([{"name": "b"}, {"name": "a"}]))
    assert [p.name for p in list_scenes(tmp_path)] == ["b", "a"]
    (tmp_path / "index.json").write_text(json.dumps([{"name": "missing"}]))
    with pytest.raises(InvalidInputError, match="missing"):
        list_scenes(tmp_path)
    with pytest.raises(InvalidInputError, match="not found"):
        list_scenes(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InvalidInputError, match="no scene"):
        list_scenes(tmp_path / "empty")


def test_malformed_scene_json_names_the_problem(tmp_path):
    ref, *scan = _frames()
    folder = write_labelled_scene(tmp_path / "s", ref, scan, [_box(10, 40, 10, 40)], expect="gap")
    meta = json.loads((folder / "scene.json").read_text())
    meta["expect"] = "maybe"
    (folder / "scene.json").write_text(json.dumps(meta))
    with pytest.raises(InvalidInputError, match="expect"):
        load_labelled_scene(folder)
    meta["expect"], meta["main_gap"] = "gap", "gap_9.png"
    (folder / "scene.json").write_text(json.dumps(meta))
    with pytest.raises(InvalidInputError, match="main_gap"):
        load_labelled_scene(folder)


@pytest.mark.slow
def test_end_to_end_on_rendered_scenes(tmp_path):
    """A rendered gap scene passes and a wall without a gap gives 'no gap'."""
    camera = sim.PinholeCamera.from_hfov(width=288, height=192)
    poses = sim.scan_poses(sim.Pose.looking_forward(np.zeros(3)), n_frames=4, step_m=0.03)
    ref_i = sim.reference_index(4)
    scene = sim.random_scene(seed=3)
    frames = sim.render_scan(scene, camera, poses, effects=sim.Effects(noise_sigma=2.0), seed=3)
    others = [f.image for i, f in enumerate(frames) if i != ref_i]
    write_labelled_scene(tmp_path / "gap", frames[ref_i].image, others, [frames[ref_i].gap_mask], expect="gap")
    wall = sim.make_scene(gap_size_m=(0.01, 0.01), gap_center_m=(30.0, 30.0))
    wall_frames = sim.render_scan(wall, camera, poses, effects=sim.Effects(noise_sigma=2.0), seed=3,
                                  require_gap_in_view=False)
    write_labelled_scene(tmp_path / "none", wall_frames[ref_i].image,
                         [f.image for i, f in enumerate(wall_frames) if i != ref_i], [], expect="none",
                         main_gap=None)
    out = run_dataset_benchmark(tmp_path, DETECTION_PRESETS["default"])
    assert out["scenes"] == 2 and out["passed"] == 2, out["rows"]
    assert out["dr"] == 1.0 and out["none_correct"] == 1
    assert json.loads(json.dumps(out, allow_nan=False))["rows"][0]["name"] == "gap"
