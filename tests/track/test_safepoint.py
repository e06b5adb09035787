"""Safe point: medians, largest inscribed ellipse, Kalman smoothing."""

import numpy as np
import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.track.safepoint import (
    SafePointFilter,
    geometric_median,
    largest_inscribed_ellipse,
    median_point,
)
from gapflyt.vehicle.airframe import BEBOP2_TX2_AXIS_RATIO


def _rect(h=200, w=300, x0=60, x1=241, y0=50, y1=131):
    m = np.zeros((h, w), bool)
    m[y0:y1, x0:x1] = True
    return m


def _l_shape():
    m = np.zeros((160, 520), bool)
    m[20:120, 20:120] = True  # thick part: a 100 px square
    m[90:120, 120:500] = True  # long thin arm, 30 px high, with more area than the square
    return m


def test_medians():
    m = _rect()
    assert median_point(m) == (150.0, 90.0)
    assert geometric_median(m) == pytest.approx((150.0, 90.0), abs=0.05)
    pts = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 12.0], [3.0, 2.0], [100.0, 80.0]])
    gm = np.array(geometric_median(pts))

    def d(x):
        return np.hypot(*(pts - x).T).sum()

    # A minimum of the summed distances, and robust: the far point barely pulls it.
    assert d(gm) <= min(d(gm + e) for e in np.vstack([np.eye(2), -np.eye(2)]) * 0.05) + 1e-9
    assert np.hypot(*(gm - [3.0, 2.0])) < 3.0
    with pytest.raises(InvalidInputError, match="empty"):
        median_point(np.zeros((10, 10), bool))
    with pytest.raises(InvalidInputError, match="empty"):
        geometric_median(np.zeros((0, 2)))


def test_ellipse_in_a_rectangle_is_centred():
    m = _rect()
    e = largest_inscribed_ellipse(m, axis_ratio=BEBOP2_TX2_AXIS_RATIO)
    assert e.center == pytest.approx((150.0, 90.0), abs=1.0)
    assert e.angle_deg == 0.0
    # The 181 x 81 px box: a 0.314 ellipse is limited by the width.
    assert e.semi_axes[0] == pytest.approx(90.0, abs=3.0)
    assert e.semi_axes[1] == pytest.approx(e.semi_axes[0] * BEBOP2_TX2_AXIS_RATIO)


def test_ellipse_in_an_l_shape_sits_in_the_thick_part():
    m = _l_shape()
    e = largest_inscribed_ellipse(m, axis_ratio=0.5)
    cx, cy = e.center
    assert 20 <= cx < 120 and 20 <= cy < 120  # in the square
    assert e.semi_axes[0] >= 49.0  # as large as the square allows (tilted along its diagonal)
    # The median lies in the thin arm, where only a 30 px high ellipse would fit.
    mx, my = median_point(m)
    assert mx > 120


def test_tilt_penalty_prefers_level_on_symmetric_shapes_and_tilts_for_a_slanted_slot():
    yy, xx = np.mgrid[:200, :200]
    disc = np.hypot(xx - 100, yy - 100) <= 60
    assert largest_inscribed_ellipse(disc, axis_ratio=0.4).angle_deg == 0.0
    # A slot slanted by 20 degrees: a level ellipse fits only a small one.
    t = np.radians(20)
    u = (xx - 100) * np.cos(t) + (yy - 100) * np.sin(t)
    v = -(xx - 100) * np.sin(t) + (yy - 100) * np.cos(t)
    slot = (np.abs(u) <= 80) & (np.abs(v) <= 20)
    e = largest_inscribed_ellipse(slot, axis_ratio=0.25, max_tilt_deg=30, tilt_penalty=0.1)
    assert e.angle_deg == pytest.approx(20.0, abs=2.5)
    assert e.center == pytest.approx((100.0, 100.0), abs=2.0)
    level = largest_inscribed_ellipse(slot, axis_ratio=0.25, max_tilt_deg=0)
    assert level.angle_deg == 0.0 and level.scale < 0.8 * e.scale


def test_ellipse_bad_input():
    with pytest.raises(InvalidInputError, match="empty"):
        largest_inscribed_ellipse(np.zeros((20, 20), bool))
    with pytest.raises(InvalidInputError, match="axis_ratio"):
        largest_inscribed_ellipse(_rect(), axis_ratio=1.5)


def test_filter_smooths_a_noisy_constant_velocity_track():
    rng = np.random.default_rng(0)
    dt = 1 / 30
    t = np.arange(90) * dt
    truth = np.column_stack([100 + 60 * t, 200 - 30 * t])
    noisy = truth + rng.normal(0, 3.0, truth.shape)
    f = SafePointFilter(measurement_std_px=3.0, acceleration_std_px_s2=20.0)
    out = np.array([f.update(z, dt).position for z in noisy])
    raw_err = np.hypot(*(noisy[30:] - truth[30:]).T).mean()
    filt_err = np.hypot(*(out[30:] - truth[30:]).T).mean()
    assert filt_err < 0.6 * raw_err
    assert f.velocity == pytest.approx((60.0, -30.0), abs=8.0)


def test_filter_predicts_through_missing_measurements():
    dt = 1 / 30
    f = SafePointFilter(measurement_std_px=1.0, acceleration_std_px_s2=5.0)
    for k in range(30):
        f.update((10 + 90 * k * dt, 50.0), dt)
    for k in range(30, 45):
        upd = f.update(None, dt)
        assert upd.predicted_only and not upd.accepted
    assert upd.position == pytest.approx((10 + 90 * 44 * dt, 50.0), abs=1.5)
    assert SafePointFilter().update(None, dt).position is None


def test_filter_gates_a_jump_then_follows_a_persistent_one():
    dt = 1 / 30
    f = SafePointFilter(measurement_std_px=1.0, acceleration_std_px_s2=10.0, max_rejections=3)
    for _ in range(20):
        f.update((100.0, 100.0), dt)
    spike = f.update((160.0, 100.0), dt)
    assert spike.rejected and spike.position[0] == pytest.approx(100.0, abs=0.5)
    back = f.update((100.0, 100.0), dt)
    assert back.accepted
    results = [f.update((160.0, 100.0), dt) for _ in range(3)]
    assert results[-1].reinitialised and f.position[0] == pytest.approx(160.0)
    with pytest.raises(InvalidInputError, match="dt"):
        f.update((1.0, 1.0), -1.0)
    with pytest.raises(InvalidInputError, match="measurement"):
        f.update((np.nan, 1.0), dt)
