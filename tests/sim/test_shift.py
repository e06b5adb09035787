"""The shift suite: settings drawn from the seed, and the ground truth of what each trial expects."""

import numpy as np
import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import Pose
from gapflyt.sim.scan import scan_poses
from gapflyt.sim.shapes import ALL_GAP_SHAPES, HELD_OUT_SHAPES
from gapflyt.sim.shift import (
    FOCAL_RANGE_PX,
    MAX_SCAN_MOTION,
    SHIFT_REPORT_SEEDS,
    SHIFT_TUNING_SEEDS,
    draw_shift_settings,
    gaps_touching_border,
    main_gap_of,
    render_shift_scan,
)
from gapflyt.sim.textures import HELD_OUT_TEXTURES, LOW_SIGNAL_TEXTURES
from gapflyt.track.safepoint import largest_inscribed_ellipse

# Tuning seeds with one trial of each kind (see draw_shift_settings).
ONE_GAP_GRAY, SEVERAL_GAPS, PARTIAL, NO_GAP = 2, 24, 25, 3


def test_settings_come_from_the_seed_alone():
    assert draw_shift_settings(7).to_dict() == draw_shift_settings(7).to_dict()
    assert draw_shift_settings(7).to_dict() != draw_shift_settings(8).to_dict()


def test_seed_splits_are_disjoint():
    assert not set(SHIFT_TUNING_SEEDS) & set(SHIFT_REPORT_SEEDS)
    assert len(SHIFT_TUNING_SEEDS) == len(SHIFT_REPORT_SEEDS) == 150


def test_report_seeds_cover_what_the_suite_promises():
    settings = [draw_shift_settings(s) for s in SHIFT_REPORT_SEEDS]
    expect = [s.expect for s in settings]
    assert 0.6 < expect.count("gap") / len(expect) < 0.9
    assert expect.count("partial") >= 8 and expect.count("none") >= 8
    assert {s.n_frames for s in settings} == set(range(1, 9))
    assert {s.reference for s in settings} == {"first", "middle", "last"}
    assert all(s.ref_index == {"first": 0, "middle": s.n_frames // 2, "last": s.n_frames}[s.reference]
               for s in settings)
    focal = [s.focal_px for s in settings]
    assert FOCAL_RANGE_PX[0] <= min(focal) < 280 and 420 < max(focal) <= FOCAL_RANGE_PX[1]
    assert {s.foreground_texture for s in settings} == set(HELD_OUT_TEXTURES)
    assert {s.background_texture for s in settings} <= set(HELD_OUT_TEXTURES) | set(LOW_SIGNAL_TEXTURES)
    assert sum(s.background_texture in LOW_SIGNAL_TEXTURES for s in settings) >= 20
    assert set(HELD_OUT_SHAPES) <= {shape for s in settings for shape in s.shapes} <= set(ALL_GAP_SHAPES)
    assert sum(len(s.shapes) > 1 for s in settings) >= 10
    for flag in ("gray", "jpeg_quality", "exposure_change", "blur_sigma", "drift", "rotation_deg"):
        values = [bool(getattr(s, flag)) for s in settings]
        assert 10 < sum(values) < len(values) - 10, flag
    # The whole scan's foreground motion stays below MAX_SCAN_MOTION of the width.
    motion = [s.n_frames * s.step_m * s.focal_px / s.z_foreground_m / 576 for s in settings]
    assert max(motion) <= MAX_SCAN_MOTION + 1e-9


def test_scan_poses_can_put_the_reference_anywhere():
    centre = Pose.looking_forward()
    first = scan_poses(centre, 3, 0.1, (1, 0, 0), ref_index=0)
    last = scan_poses(centre, 3, 0.1, (1, 0, 0), ref_index=3)
    assert np.allclose(first[0].position, 0) and np.allclose(first[3].position, [0.3, 0, 0])
    assert np.allclose(last[3].position, 0) and np.allclose(last[0].position, [-0.3, 0, 0])
    assert [p.position.tolist() for p in scan_poses(centre, 4, 0.1)] == \
        [p.position.tolist() for p in scan_poses(centre, 4, 0.1, ref_index=2)]
    with pytest.raises(InvalidInputError, match="ref_index"):
        scan_poses(centre, 3, 0.1, ref_index=4)


def test_gaps_touching_border():
    inner, edge = np.zeros((6, 8), bool), np.zeros((6, 8), bool)
    inner[2:4, 2:5] = True
    edge[1:3, 6:8] = True
    assert gaps_touching_border([inner, edge]) == (1,)


@pytest.mark.slow
def test_one_gap_gray_trial():
    scan = render_shift_scan(ONE_GAP_GRAY, 144, 96)
    s = scan.settings
    assert s.expect == "gap" and s.gray and len(scan.frames) == s.n_frames + 1
    assert all(f.shape == (96, 144) and f.dtype == np.uint8 for f in scan.frames)
    assert len(scan.gaps) == 1 and scan.main_gap == 0 and scan.touching_border == ()
    again = render_shift_scan(ONE_GAP_GRAY, 144, 96)
    assert all(np.array_equal(a, b) for a, b in zip(scan.frames, again.frames))


@pytest.mark.slow
def test_main_gap_is_the_best_vehicle_fit_not_the_most_pixels():
    yy, xx = np.mgrid[:96, :144]
    slot = (abs(xx - 30) < 6) & (abs(yy - 48) < 40)  # 11 × 79 px: more pixels than the disc, a thin fit
    disc = (xx - 100) ** 2 + (yy - 48) ** 2 < 15 ** 2
    assert slot.sum() > disc.sum()
    assert main_gap_of([slot, disc]) == 1
    assert main_gap_of([disc, slot]) == 0
    # Equal fits (a one-pixel tail leaves the largest ellipse as it is): the larger area.
    tailed = disc | ((yy == 48) & (xx > 100) & (xx < 130))
    assert largest_inscribed_ellipse(tailed).score == largest_inscribed_ellipse(disc).score
    assert main_gap_of([disc, tailed]) == 1 and main_gap_of([tailed, disc]) == 0
    with pytest.raises(InvalidInputError, match="at least one gap"):
        main_gap_of([])


@pytest.mark.slow
def test_several_gaps_trial_names_the_best_vehicle_fit():
    scan = render_shift_scan(SEVERAL_GAPS, 144, 96)
    assert scan.expect == "gap" and len(scan.gaps) == len(scan.settings.shapes) == 3
    fits = [largest_inscribed_ellipse(m).score for m in scan.gaps]
    assert scan.main_gap == int(np.argmax(fits)) and scan.touching_border == ()
    union = np.zeros_like(scan.gaps[0])
    for m in scan.gaps:
        assert not np.any(union & m)
        union |= m


@pytest.mark.slow
def test_partial_trial_gap_runs_out_of_the_image_at_its_border():
    scan = render_shift_scan(PARTIAL, 144, 96)
    assert scan.expect == "partial" and scan.touching_border == (scan.main_gap,)
    side = {"left": scan.gaps[0][:, 0], "right": scan.gaps[0][:, -1],
            "top": scan.gaps[0][0], "bottom": scan.gaps[0][-1]}[scan.settings.border]
    assert side.any()


@pytest.mark.slow
def test_no_gap_trial():
    scan = render_shift_scan(NO_GAP, 144, 96)
    assert scan.expect == "none" and scan.gaps == [] and scan.main_gap is None
    assert scan.scene.gap_polygon is None
