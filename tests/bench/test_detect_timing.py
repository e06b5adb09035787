"""The run-time reference of ``bench detect`` is timed inside the workers, under the trials' load."""

import pytest

from gapflyt.bench.detect import (
    REFERENCE_EVERY,
    DetectionBenchConfig,
    detection_trial,
    summarize_detection_trials,
)


def _row(seed, ms, reference_ms=None):
    row = {"seed": seed, "coverage": 1.0, "false_negative": 0.0, "false_positive": 0.0, "iou": 1.0, "ms": ms,
           "timings_ms": {"total": ms}}
    if reference_ms is not None:
        row["timings_ms"]["reference"] = reference_ms
    return row


def test_ratio_uses_the_references_timed_in_the_workers():
    rows = [_row(0, 50.0, 200.0), _row(1, 60.0), _row(2, 70.0), _row(5, 80.0, 100.0), _row(10, 90.0, 150.0)]
    out = summarize_detection_trials(rows, [r["seed"] for r in rows], DetectionBenchConfig(), 2, reference_ms=1000.0)
    assert out["median_ms"] == 70.0
    assert out["reference_ms"] == 150.0  # median of the three in-worker timings, not the one timed alone
    assert out["ratio_to_reference"] == pytest.approx(70.0 / 150.0)
    assert out["reference_alone_ms"] == 1000.0
    assert out["ratio_to_reference_alone"] == pytest.approx(0.07)
    assert out["reference_timings"] == 3


def test_without_in_worker_timings_the_reference_timed_alone_stands_in():
    rows = [_row(1, 40.0), _row(2, 60.0)]
    out = summarize_detection_trials(rows, [1, 2], DetectionBenchConfig(), 1, reference_ms=100.0)
    assert out["reference_ms"] == 100.0 and out["ratio_to_reference"] == pytest.approx(0.5)
    assert "alone" in out["reference"]


@pytest.mark.slow
def test_every_few_seeds_a_trial_times_the_reference_on_its_own_frames():
    config = DetectionBenchConfig(image_width=144, image_height=96)
    timed = detection_trial(REFERENCE_EVERY, config)
    untimed = detection_trial(REFERENCE_EVERY + 1, config)
    assert timed["timings_ms"]["reference"] > 0
    assert "reference" not in untimed["timings_ms"]
