"""An opening cut at the middle of its own depth step (:mod:`gapflyt.perception.stepcut`)."""

import numpy as np
import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.perception.params import DetectionParams
from gapflyt.perception.stepcut import MAX_STEP_GROWTH, grow_to_step_middle, step_levels

H, W = 192, 288
DIAG = float(np.hypot(H, W))


def _u_shape():
    """A U-shaped gap whose arms read far (2.0) and whose thin bottom bar the flow smeared to 1.4."""
    proxy = np.ones((H, W), np.float32)
    gap = np.zeros((H, W), bool)
    gap[60:130, 100:118] = True  # left arm
    gap[60:130, 150:168] = True  # right arm
    gap[118:130, 100:168] = True  # bottom bar
    proxy[gap] = 2.0
    proxy[118:130, 118:150] = 1.4
    return proxy, gap


def test_a_thin_part_below_the_global_level_joins_its_candidate():
    proxy, gap = _u_shape()
    arm = np.zeros((H, W), bool)
    arm[62:116, 102:116] = True  # the core of one arm, as a level set above half the span finds it
    grown = grow_to_step_middle(arm, proxy, DIAG, fraction=0.25, reach_fraction=1.5)
    # The whole arm and the bar (at 40 % of the step) join, as far as 1.5 equivalent radii reach; no wall does.
    left_arm = gap.copy()
    left_arm[:, 118:] = False
    bar = np.zeros((H, W), bool)
    bar[118:130, 118:150] = True
    assert np.count_nonzero(grown & left_arm) == left_arm.sum()
    assert np.count_nonzero(grown & bar) >= 0.5 * bar.sum()
    assert np.count_nonzero(grown & ~gap) == 0


def test_the_cut_follows_the_candidates_own_step_not_the_images():
    proxy = np.ones((H, W), np.float32)
    yy, xx = np.mgrid[:H, :W]
    near_gap = (yy - 96) ** 2 + (xx - 80) ** 2 < 25 ** 2
    proxy[near_gap] = 1.6  # a gap whose far side is near: below a quarter of the span set by the other
    proxy[(yy - 96) ** 2 + (xx - 220) ** 2 < 25 ** 2] = 6.0
    core = (yy - 96) ** 2 + (xx - 80) ** 2 < 12 ** 2
    inside, rim = step_levels(core, proxy, DIAG)
    assert inside == pytest.approx(1.6) and rim == pytest.approx(1.6)  # ring of 12 px lies in the gap
    grown = grow_to_step_middle(near_gap & (xx < 75), proxy, DIAG, fraction=0.5, reach_fraction=2.5)
    assert np.count_nonzero(grown ^ near_gap) <= 0.02 * near_gap.sum()


def test_a_cut_that_leaks_into_the_border_or_grows_too_much_is_refused():
    proxy = np.ones((H, W), np.float32)
    proxy[:, :40] = 1.5  # a far strip running out of the image at the left
    blob = np.zeros((H, W), bool)
    blob[90:100, 44:54] = True
    proxy[blob] = 2.0
    proxy[85:105, 38:60] = np.maximum(proxy[85:105, 38:60], 1.5)  # joins the strip
    assert np.array_equal(grow_to_step_middle(blob, proxy, DIAG, fraction=0.25, reach_fraction=3.0), blob)
    # Away from the border, growth beyond MAX_STEP_GROWTH times the area is refused too.
    proxy = np.ones((H, W), np.float32)
    small = np.zeros((H, W), bool)
    small[90:96, 140:146] = True
    proxy[60:130, 110:180] = 1.5
    proxy[small] = 2.0
    grown = grow_to_step_middle(small, proxy, DIAG, fraction=0.25, reach_fraction=10.0)
    assert grown.sum() <= MAX_STEP_GROWTH * small.sum()


def test_a_candidate_that_does_not_stand_out_is_left_alone():
    proxy = np.ones((H, W), np.float32)
    blob = np.zeros((H, W), bool)
    blob[80:110, 120:150] = True
    assert np.array_equal(grow_to_step_middle(blob, proxy, DIAG), blob)
    assert not grow_to_step_middle(np.zeros((H, W), bool), proxy, DIAG).any()


@pytest.mark.parametrize("field, value", [("step_cut_fraction", 0.0), ("step_cut_fraction", 1.0),
                                          ("upsampled_step_cut_fraction", 1.5), ("step_cut_fraction", "half"),
                                          ("step_cut_reach", 0.0)])
def test_step_cut_parameters_are_checked(field, value):
    with pytest.raises(InvalidInputError, match=field):
        DetectionParams(**{field: value})
    assert DetectionParams(step_cut_fraction=None).step_cut_fraction is None
