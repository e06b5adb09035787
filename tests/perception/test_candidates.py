"""The candidate search: a region past the wall's edge does not hide a gap fully in view."""

import numpy as np

from gapflyt.perception.candidates import _search, choose_opening
from gapflyt.perception.parallax import xi_from_depth_proxy
from gapflyt.perception.params import DetectionParams


def _proxy():
    h, w = 192, 288
    proxy = np.ones((h, w), np.float32)
    proxy[:30, :] = 30.0  # far side seen past the wall's top edge (almost no flow): runs out of the image
    yy, xx = np.mgrid[:h, :w]
    gap = (yy - 110) ** 2 + (xx - 150) ** 2 < 28 ** 2
    proxy[gap] = 2.2  # the gap: its far side 2.2x the wall's depth
    return proxy, gap


def test_a_far_region_past_the_border_does_not_hide_the_gap():
    proxy, gap = _proxy()
    xi = xi_from_depth_proxy(proxy)
    diag = float(np.hypot(*proxy.shape))
    first = _search(proxy, xi, DetectionParams(), diag, upsampled=False)
    # The levels of one search are shares of the farthest depth: the gap falls below all of them.
    assert not any(np.count_nonzero(m & gap) > 0.5 * gap.sum() for m in first.openings)
    choice = choose_opening(proxy, xi, DetectionParams(), diag, upsampled=False)
    assert choice.openings and choice.border_cut is not None
    best = choice.openings[0]
    assert np.count_nonzero(best & gap) >= 0.9 * gap.sum()
    assert np.count_nonzero(best & ~gap) <= 0.2 * gap.sum()
