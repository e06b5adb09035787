import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gapflyt.errors import InvalidInputError
from gapflyt.perception.metrics import (
    DETECTION_COVERAGE_THRESHOLD,
    TrialScore,
    aggregate,
    score_detection,
)


def _rect(shape, y0, y1, x0, x1):
    m = np.zeros(shape, bool)
    m[y0:y1, x0:x1] = True
    return m


def test_score_matches_hand_counts():
    g = _rect((20, 20), 5, 15, 5, 15)  # 100 px
    o = _rect((20, 20), 5, 15, 8, 18)  # 100 px, 70 inside G
    s = score_detection(g, o)
    assert s.coverage == pytest.approx(0.70)
    assert s.false_negative == pytest.approx(0.30)
    # The paper normalises false positives by |G|, not |O|.
    assert s.false_positive == pytest.approx(0.30)
    assert s.iou == pytest.approx(70 / 130)
    assert not s.detected


def test_threshold_is_inclusive():
    assert TrialScore(DETECTION_COVERAGE_THRESHOLD, 0.25, 0.0, 0.75).detected


def test_aggregate_uses_successful_trials_only_for_afn_afp():
    scores = [
        TrialScore(0.9, 0.1, 0.02, 0.88),
        TrialScore(0.8, 0.2, 0.00, 0.80),
        TrialScore(0.1, 0.9, 3.00, 0.02),  # a miss: excluded from AFN/AFP
    ]
    stats = aggregate(scores)
    assert stats.dr == pytest.approx(2 / 3)
    assert stats.afn == pytest.approx(0.15)
    assert stats.afp == pytest.approx(0.01)
    assert stats.detections == 2


def test_aggregate_all_missed_gives_nan_afn():
    stats = aggregate([TrialScore(0.0, 1.0, 0.0, 0.0)])
    assert stats.dr == 0 and math.isnan(stats.afn) and math.isnan(stats.afp)


def test_bad_inputs_are_named():
    g = _rect((10, 10), 2, 5, 2, 5)
    with pytest.raises(InvalidInputError, match="ground-truth mask is empty"):
        score_detection(np.zeros((10, 10), bool), g)
    with pytest.raises(InvalidInputError, match="opening mask is 9x10"):
        score_detection(g, np.zeros((9, 10), bool))
    with pytest.raises(InvalidInputError, match="no trials"):
        aggregate([])


@settings(max_examples=50, deadline=None)
@given(
    st.integers(0, 15), st.integers(1, 15), st.integers(0, 15), st.integers(1, 15),
    st.integers(0, 15), st.integers(1, 15), st.integers(0, 15), st.integers(1, 15),
)
def test_fractions_are_consistent(gy, gh, gx, gw, oy, oh, ox, ow):
    g = _rect((32, 32), gy, gy + gh, gx, gx + gw)
    o = _rect((32, 32), oy, oy + oh, ox, ox + ow)
    s = score_detection(g, o)
    assert s.coverage + s.false_negative == pytest.approx(1.0)
    assert 0.0 <= s.iou <= 1.0
    assert s.iou <= s.coverage + 1e-12
