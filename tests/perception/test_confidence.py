"""The detection confidence is a calibrated probability (issue 13, point 8)."""

from __future__ import annotations

import numpy as np
import pytest

from gapflyt.bench.detect import DetectionBenchConfig, render_trial_scan
from gapflyt.constants import SCAN_STEP_M
from gapflyt.errors import InvalidInputError, NoMotionError
from gapflyt.perception.confidence import (
    CALIBRATION,
    EVIDENCE_FEATURES,
    OpeningEvidence,
    confidence_from_evidence,
    expected_calibration_error,
    fit_calibration,
)
from gapflyt.perception.detect import detect_gap
from gapflyt.perception.metrics import score_detection

TYPICAL = OpeningEvidence(depth_contrast=0.8, motion_px=8.0, texture=20.0, area_fraction=0.05, n_frames=4,
                          flow_quality=0.9, n_openings=1)


def _evidence(rng, n):
    return [OpeningEvidence(depth_contrast=float(rng.uniform(0.15, 3)), motion_px=float(rng.uniform(1, 30)),
                            texture=float(rng.uniform(3, 60)), area_fraction=float(rng.uniform(0.002, 0.3)),
                            n_frames=int(rng.integers(1, 9)), flow_quality=float(rng.uniform(0.5, 1)),
                            n_openings=int(rng.integers(1, 4))) for _ in range(n)]


def test_the_stored_model_has_its_provenance_and_every_feature():
    assert CALIBRATION["features"] == list(EVIDENCE_FEATURES)
    assert len(CALIBRATION["weights"]) == len(EVIDENCE_FEATURES)
    assert "seeds" in CALIBRATION["provenance"] or "0-149" in CALIBRATION["provenance"]


def test_confidence_grows_with_area_and_frames_and_falls_with_rival_openings():
    # The directions the fits on the benchmark agree on. (Depth contrast is not among them: among openings
    # that passed the detector's contrast test, a larger contrast is as often a wrong match as a gap.)
    from dataclasses import replace

    base = confidence_from_evidence(TYPICAL)
    assert 0.0 < base < 1.0
    assert confidence_from_evidence(replace(TYPICAL, area_fraction=0.005)) < base
    assert confidence_from_evidence(replace(TYPICAL, n_frames=1)) < base
    assert confidence_from_evidence(replace(TYPICAL, n_openings=3)) < base


def test_fit_recovers_a_known_logistic_model_and_its_confidences_are_calibrated():
    rng = np.random.default_rng(0)
    evidence = _evidence(rng, 4000)
    truth = {"features": list(EVIDENCE_FEATURES), "weights": [1.0, -0.5, 0.0, 0.8, 0.3, 0.0, 0.0], "intercept": 3.0}
    p = np.array([confidence_from_evidence(e, truth) for e in evidence])
    right = rng.random(len(p)) < p
    model = fit_calibration(evidence, right, l2=1e-4)
    assert np.allclose(model["weights"], truth["weights"], atol=0.25)
    fitted = [confidence_from_evidence(e, model) for e in evidence]
    assert expected_calibration_error(fitted, right) < 0.03
    # A confidence that ignores the evidence is far off.
    assert expected_calibration_error([0.99] * len(right), right) > 0.1


def test_fit_refuses_one_outcome_and_too_few_pairs():
    evidence = _evidence(np.random.default_rng(1), 20)
    with pytest.raises(InvalidInputError, match="both"):
        fit_calibration(evidence, [True] * 20)
    with pytest.raises(InvalidInputError, match=">= 10"):
        fit_calibration(evidence[:5], [True, False] * 2 + [True])


def _scan(seed, step_fraction=1.0):
    _, frames, ref = render_trial_scan(seed, DetectionBenchConfig(step_m=SCAN_STEP_M * step_fraction))
    return frames[ref], [f.image for i, f in enumerate(frames) if i != ref]


@pytest.mark.slow
def test_a_hover_gives_no_motion_not_a_confident_opening():
    # 1 % of the scan step: the frames move by about 0.1 px, as in a hover.
    ref, others = _scan(0, step_fraction=0.01)
    with pytest.raises(NoMotionError, match="too little motion"):
        detect_gap(ref.image, others)


def test_noise_frames_are_not_matched_to_the_reference():
    rng = np.random.default_rng(3)
    for size in ((16, 24), (48, 40), (96, 96)):
        frames = [rng.integers(0, 256, size, dtype=np.uint8) for _ in range(3)]
        with pytest.raises(InvalidInputError, match="matched to the reference"):
            detect_gap(frames[0], frames[1:])


@pytest.mark.slow
def test_confidence_matches_the_share_right_on_held_out_seeds():
    # Report seeds of the own benchmark at full and at a third of the step (never used in the fit).
    conf, right = [], []
    for seed in range(1000, 1012):
        ref, others = _scan(seed, step_fraction=1.0 if seed % 2 else 0.35)
        det = detect_gap(ref.image, others)
        if det.found:
            s = score_detection(ref.gap_mask, det.opening)
            conf.append(det.confidence)
            right.append(s.coverage >= 0.75 and s.false_positive <= 0.10)
    assert len(conf) >= 10
    # 12 trials: the share right is known to about ±0.1; the mean confidence must agree within 0.15.
    assert abs(np.mean(conf) - np.mean(right)) <= 0.15


def test_the_stored_model_loads_from_its_file_and_a_broken_one_is_refused():
    import json

    from gapflyt.perception.confidence import load_calibration

    assert load_calibration() == CALIBRATION
    broken = dict(CALIBRATION, weights=CALIBRATION["weights"][:-1])
    with pytest.raises(InvalidInputError, match="one weight"):
        load_calibration(json.dumps(broken))
    with pytest.raises(InvalidInputError, match="provenance"):
        load_calibration(json.dumps(dict(CALIBRATION, provenance="")))


def test_the_calibration_error_of_a_small_sample_has_a_noise_floor():
    from gapflyt.perception.confidence import calibration_error_spread

    rng = np.random.default_rng(3)
    confidence = rng.uniform(0.3, 1.0, 100)
    right = rng.random(100) < confidence  # calibrated by construction
    small = calibration_error_spread(confidence, right, draws=200)
    assert small["calibrated_ci95"][0] <= small["ece"] <= small["bootstrap_ci95"][1]
    # A hundred openings of a perfect model show an ECE of several hundredths; ten times as many, less.
    assert small["calibrated_mean"] > 0.03
    many = rng.uniform(0.3, 1.0, 1000)
    large = calibration_error_spread(many, rng.random(1000) < many, draws=200)
    assert large["calibrated_mean"] < small["calibrated_mean"] / 2
    # A model that is overconfident by 0.3 lies far above its noise floor.
    off = calibration_error_spread(np.minimum(confidence + 0.3, 1.0), right, draws=200)
    assert off["ece"] > off["calibrated_ci95"][1]
    with pytest.raises(InvalidInputError):
        calibration_error_spread([0.5], [True, False])
