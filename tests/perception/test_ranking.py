"""Openings ranked by the vehicle's largest inscribed ellipse, computed on reduced masks."""

import numpy as np
import pytest

from gapflyt.perception.openings import rank_openings, vehicle_fit
from gapflyt.track.safepoint import largest_inscribed_ellipse

H, W = 384, 576
YY, XX = np.mgrid[:H, :W]


@pytest.mark.parametrize("mask", [
    ((YY - 150) ** 2 / 60 ** 2 + (XX - 200) ** 2 / 90 ** 2) < 1,  # large ellipse: reduced 2.2 times
    (abs(YY - 300) < 12) & (abs(XX - 400) < 80),  # slot
    ((YY - 100) ** 2 + (XX - 450) ** 2) < 40 ** 2,  # disc smaller than the ranking size
])
def test_the_ranking_fit_is_within_one_percent_of_the_full_size_fit(mask):
    assert vehicle_fit(mask) == pytest.approx(largest_inscribed_ellipse(mask).score, rel=0.01)


def test_openings_are_ranked_by_vehicle_fit_not_pixel_count():
    # A tall narrow opening has more pixels than a wide low one that fits the flat vehicle better.
    tall = (abs(YY - 190) < 150) & (abs(XX - 100) < 20)
    wide = (abs(YY - 190) < 25) & (abs(XX - 400) < 100)
    assert tall.sum() > wide.sum()
    order, fits = rank_openings([tall, wide])
    assert order == [1, 0]
    assert fits[1] > fits[0]
    assert rank_openings([wide]) == ([0], [None])
