"""Label sets F and B of an opening."""

import numpy as np
import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.track.labelsets import equivalent_diameter_px, label_sets


def _disc(h=200, w=300, cx=150.0, cy=100.0, r=40.0):
    yy, xx = np.mgrid[:h, :w]
    return np.hypot(xx - cx, yy - cy) <= r, np.hypot(xx - cx, yy - cy)


def test_ring_and_core_follow_the_radii():
    opening, dist = _disc()
    sets = label_sets(opening, outer_radius_px=20, inner_radius_px=5, core_radius_px=10)
    f, b = sets.foreground, sets.background
    assert not (f & opening).any()
    assert f[(dist > 46) & (dist < 59)].all()
    assert not f[(dist < 44) | (dist > 61)].any()
    assert b[dist < 29].all() and not b[dist > 31].any()
    assert (sets.outer_radius_px, sets.inner_radius_px, sets.core_radius_px) == (20, 5, 10)


@pytest.mark.parametrize("shape,r", [((384, 576), 80.0), ((32, 48), 7.0)])
def test_default_radii_scale_with_the_opening(shape, r):
    h, w = shape
    opening, _ = _disc(h, w, w / 2, h / 2, r)
    sets = label_sets(opening)
    d = equivalent_diameter_px(opening)
    assert sets.outer_radius_px == pytest.approx(0.30 * d)
    assert sets.foreground.any() and sets.background.any()
    assert sets.inner_radius_px >= 1.0 and sets.outer_radius_px > sets.inner_radius_px


def test_thin_opening_keeps_a_core_by_default():
    opening = np.zeros((100, 200), bool)
    opening[48:51, 20:180] = True  # a 3 px slot
    assert label_sets(opening).background.any()
    assert not label_sets(opening, core_radius_px=5).background.any()


def test_opening_at_the_border_is_not_eroded_from_the_border():
    opening = np.zeros((100, 100), bool)
    opening[:, :40] = True
    b = label_sets(opening, outer_radius_px=10, inner_radius_px=2, core_radius_px=5).background
    assert b[50, 0] and not b[50, 36]


def test_bad_input():
    with pytest.raises(InvalidInputError, match="empty"):
        label_sets(np.zeros((50, 50), bool))
    with pytest.raises(InvalidInputError, match="shape"):
        label_sets(np.ones(10, bool))
    opening, _ = _disc()
    with pytest.raises(InvalidInputError, match="ring"):
        label_sets(opening, outer_radius_px=3, inner_radius_px=5)
    with pytest.raises(InvalidInputError, match=">= 0"):
        label_sets(opening, core_radius_px=-1)
