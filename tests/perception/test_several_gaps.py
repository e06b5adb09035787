"""A rendered wall with two gaps: detection lists both, the one the vehicle fits through best first.

The wall has a tall, narrow slot and a round gap. The slot covers more pixels, but the flat vehicle
ellipse fits the round gap better, so the round gap must lead (issue 10, point 3). Tolerances: each
listed opening covers at least 75 % of its own gap; the main one (what the vehicle flies through) spills at
most 10 % of its pixels outside it, the slot at most half: a rim error of a few pixels is a large share of
a narrow slot (measured 2026-12-15: 30 % on brick, a 7 px band around a slot ~25 px wide).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from shapely import affinity

from gapflyt import sim
from gapflyt.perception.detect import detect_gap
from gapflyt.sim.shapes import make_gap_shape

MIN_COVERAGE = 0.75
MAX_MAIN_SPILL_FRACTION = 0.10
MAX_OTHER_SPILL_FRACTION = 0.50


def _slot_and_round_gap_scene(foreground: str, background: str):
    scene = sim.make_scene("rectangle", 2.0, 5.0, foreground_texture=foreground, background_texture=background,
                           seed=3)
    slot = affinity.translate(make_gap_shape("rectangle", 0.16, 0.9), -0.4, 0.0)
    round_gap = affinity.translate(make_gap_shape("circle", 0.42, 0.42), 0.45, 0.2)
    scene.foreground.set_holes([slot, round_gap])
    return scene


@pytest.mark.slow
@pytest.mark.parametrize("foreground, background", [("brick", "grass"), ("text", "coffee")])
def test_both_gaps_are_listed_and_the_better_fit_leads(scan_frames, foreground, background):
    reference, scan = scan_frames(_slot_and_round_gap_scene(foreground, background))
    slot_mask, round_mask = reference.gap_masks
    assert slot_mask.sum() > round_mask.sum(), "the scene must put pixel count and fit at odds"

    det = detect_gap(reference.image, scan, max_workers=1)
    assert det.found, det.reason
    assert len(det.openings) == 2
    fits = [o.vehicle_fit_px for o in det.openings]
    assert fits == sorted(fits, reverse=True)
    for opening, gap, spill in zip(det.openings, (round_mask, slot_mask),
                                   (MAX_MAIN_SPILL_FRACTION, MAX_OTHER_SPILL_FRACTION)):
        inside = np.count_nonzero(opening.mask & gap)
        assert inside >= MIN_COVERAGE * gap.sum()
        assert opening.mask.sum() - inside <= spill * opening.mask.sum()
    assert np.array_equal(det.opening, det.openings[0].mask)

    summary = json.loads(json.dumps(det.summary(), allow_nan=False))
    assert [o["vehicle_fit_px"] for o in summary["openings"]] == [round(f, 3) for f in fits]
