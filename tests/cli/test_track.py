"""Tracking on rendered approach sequences: masks vs truth, baselines, `gapflyt track`, `bench track`."""

import csv
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from gapflyt import sim
from gapflyt.bench import track as bench_track
from gapflyt.cli import EXIT_BAD_INPUT, EXIT_NO_GAP, app
from gapflyt.errors import InvalidInputError, NoGapFoundError
from gapflyt.sim.approach import approach_poses, render_approach
from gapflyt.track.matching import MATCHING_METHODS, FeatureMatchTracker
from gapflyt.track.tracker import GapTracker, TrackState

runner = CliRunner()


def _invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def _iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


@pytest.fixture(scope="module")
def approach():
    """31 frames towards a random gap with sway and jitter, true opening per frame."""
    camera = sim.PinholeCamera.from_hfov()
    poses = approach_poses(sim.Pose.looking_forward(), 31, 0.8, 30, 0.05, 0.03, 0.2, seed=4)
    return render_approach(sim.random_scene(4), camera, poses, seed=4, effects=sim.Effects(noise_sigma=2.0))


@pytest.mark.slow
def test_propagated_masks_stay_on_the_true_opening(approach):
    tracker = GapTracker(approach.images[0], approach.gap_masks[0])
    for k in range(1, 31):
        step = tracker.step(approach.images[k])
        assert step.state is not TrackState.LOST
    truth = approach.gap_masks[30]
    assert truth.sum() > 1.3 * approach.gap_masks[0].sum()  # the gap has grown: a real test
    assert _iou(step.opening, truth) >= 0.8
    # B lies inside the true opening, F outside it.
    assert (step.background & truth).sum() >= 0.9 * step.background.sum()
    assert (step.foreground & truth).sum() <= 0.1 * step.foreground.sum()


def test_predicted_klt_recovers_from_a_jolt(approach):
    tracker = GapTracker(approach.images[0], approach.gap_masks[0])
    for k in range(1, 6):
        tracker.step(approach.images[k])
    before = np.array(tracker.last_step.safe_point_raw)
    # A 12 px jolt the constant-velocity prediction cannot foresee.
    jolted = np.roll(approach.images[6], 12, axis=1)
    step = tracker.step(jolted)
    assert step.state is not TrackState.LOST
    assert step.safe_point_raw[0] - before[0] == pytest.approx(12, abs=2.5)


@pytest.mark.slow
@pytest.mark.parametrize("method", MATCHING_METHODS)
def test_each_matching_baseline_tracks_a_short_approach(approach, method):
    tracker = FeatureMatchTracker(approach.images[0], approach.gap_masks[0], method=method)
    errors = []
    for k in range(1, 9):
        step = tracker.step(approach.images[k])
        assert step.state is not TrackState.LOST, step.message
        assert not (step.reset_foreground or step.reset_background)
        errors.append(np.hypot(*(np.array(step.safe_point_filtered) - approach.safe_points[k])))
    assert np.median(errors) < 5.0
    assert step.n_foreground + step.n_background > 0


def test_unknown_matching_method_is_a_clear_error(approach):
    with pytest.raises(InvalidInputError, match="unknown matching method"):
        FeatureMatchTracker(approach.images[0], approach.gap_masks[0], method="surf")
    with pytest.raises(InvalidInputError, match="unknown tracking method"):
        bench_track.make_tracker("surf", approach.images[0], approach.gap_masks[0])


def test_theoretical_max_speed_reproduces_the_paper():
    # Table III: 2 ms -> 8 m/s, 40 ms -> 0.4 m/s at Z_F 2.6 m, Z_B 5.7 m (f about 300 px).
    f = 2.6 * 5.7 / (3.1 * 0.016)
    assert bench_track.theoretical_max_speed(0.002, f) == pytest.approx(8.0, rel=1e-6)
    assert bench_track.theoretical_max_speed(0.040, f) == pytest.approx(0.4, rel=1e-6)
    with pytest.raises(InvalidInputError):
        bench_track.theoretical_max_speed(0.002, f, 5.7, 2.6)


def test_track_losses_are_runs_of_lost_frames():
    def rec(err, lost=False):
        return {"error_px": err, "lost": lost}

    records = [rec(0.0), rec(1.0), rec(50.0), rec(60.0), rec(1.0), rec(2.0, lost=True), rec(1.0)]
    assert bench_track.count_track_losses(records, 35.0) == (2, 3)


@pytest.mark.slow
def test_track_cli_writes_csv_video_and_summary(tmp_path):
    result = _invoke("track", "--seed", 3, "--out", tmp_path, "--frames", 12)
    assert result.exit_code == 0, result.output
    assert "median" in result.output and "track losses" in result.output
    with (tmp_path / "track.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == list(bench_track.FRAME_COLUMNS)
    assert len(rows) == 12 and rows[0]["state"] == "INITIALISED"
    assert all(float(r["error_px"]) < 10 for r in rows)
    import imageio.v3 as iio

    video = iio.imread(tmp_path / "track.mp4", plugin="pyav")
    assert video.shape == (12, 384, 576, 3)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["track_losses"] == 0


def test_track_cli_reports_a_failed_detection_with_exit_3(tmp_path, monkeypatch):
    def no_gap(seed, config=None):
        raise NoGapFoundError(f"no gap found in the scan of seed {seed}: no candidate blob")

    monkeypatch.setattr(bench_track, "render_track_sequence", no_gap)
    result = _invoke("track", "--seed", 1, "--out", tmp_path)
    assert result.exit_code == EXIT_NO_GAP
    assert "no gap found" in result.output


@pytest.mark.slow
def test_bench_track_json_has_the_table_rows(tmp_path):
    out = tmp_path / "t.json"
    result = _invoke("bench", "track", "--sequences", 1, "--frames", 6, "--first-seed", 3, "--json", out)
    assert result.exit_code == 0, result.output
    assert "v_max = 1 px * Z_F * Z_B" in result.output
    data = json.loads(out.read_text())
    assert [r["method"] for r in data["rows"]] == list(bench_track.TRACK_METHODS)
    for row in data["rows"]:
        for key in ("median_ms", "err_median_px", "err_p95_px", "track_losses", "vmax_mps"):
            assert key in row
        assert row["median_ms"] > 0 and row["vmax_mps"] > 0
    assert data["seeds"] == [3] and "machine" in data and data["vmax_formula"]


@pytest.mark.parametrize(
    "args, message",
    [
        (("bench", "track", "--sequences", 0), "--sequences"),
        (("bench", "track", "--workers", 0), "--workers"),
        (("bench", "track", "--method", "surf"), "unknown tracking method"),
        (("track", "--frames", 1), "--frames"),
        (("track", "--method", "surf"), "unknown tracking method"),
        (("track", "--seed", -1), "--seed"),
    ],
)
def test_bad_input_exits_2_with_a_message(args, message):
    result = _invoke(*args)
    assert result.exit_code == EXIT_BAD_INPUT
    assert message in result.output


def _tracking_peak_bytes(monkeypatch, tmp_path, frames: int, width: int, height: int) -> int:
    """Peak traced memory of ``gapflyt track`` from after the scan's detection to the end, bytes."""
    import tracemalloc

    detect_and_set_up = bench_track.render_track_sequence

    def then_reset_peak(*args, **kwargs):
        sequence = detect_and_set_up(*args, **kwargs)
        tracemalloc.reset_peak()  # the scan's detection is the same for every --frames
        return sequence

    monkeypatch.setattr(bench_track, "render_track_sequence", then_reset_peak)
    tracemalloc.start()
    try:
        result = _invoke("track", "--seed", 3, "--out", tmp_path / str(frames), "--frames", frames,
                         "--width", width, "--height", height)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert result.exit_code == 0, result.output
    assert len((tmp_path / str(frames) / "track.csv").read_text().splitlines()) == frames + 1
    return peak


@pytest.mark.slow
def test_track_memory_does_not_grow_with_the_frame_count(monkeypatch, tmp_path):
    # Frames are rendered, tracked and encoded one at a time: 75 more frames may add their CSV records
    # (~1.5 kB each) but not their pictures. Holding them (image, mask, overlay: ~2.3 frame sizes each)
    # would add ~170 frame sizes; the bound allows 15, plus 0.5 MB of slack for the allocator's noise.
    width, height = 96, 64
    _tracking_peak_bytes(monkeypatch, tmp_path, 3, width, height)  # first imports and caches left out
    short = _tracking_peak_bytes(monkeypatch, tmp_path, 25, width, height)
    long = _tracking_peak_bytes(monkeypatch, tmp_path, 100, width, height)
    assert long - short < 15 * width * height * 3 + 500_000, (short, long)


@pytest.mark.parametrize("frames", [1801, 100_000])
def test_track_refuses_too_many_frames_before_any_work(tmp_path, frames):
    result = _invoke("track", "--frames", frames, "--out", tmp_path / "out")
    assert result.exit_code == EXIT_BAD_INPUT
    assert "--frames must be at most 1800" in result.output
    assert not (tmp_path / "out").exists()
