"""The FOE expansion model (Algorithm 1): fitting, degeneracies, propagation."""

import numpy as np
import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.track.expansion import (
    FitStatus,
    fit_expansion,
    propagate_mask,
    propagate_points,
)


def _expanding_points(n=150, alpha=0.025, foe=(310.0, 170.0), noise=0.15, outliers=0.2, seed=0):
    rng = np.random.default_rng(seed)
    p0 = rng.uniform([0, 0], [576, 384], (n, 2))
    p1 = p0 + alpha * (p0 - np.array(foe)) + rng.normal(0, noise, (n, 2))
    n_out = int(outliers * n)
    p1[:n_out] += rng.uniform(-15, 15, (n_out, 2))
    return p0, p1


@pytest.mark.parametrize("alpha_from", ["xy", "x"])
@pytest.mark.parametrize("alpha,foe", [(0.025, (310.0, 170.0)), (0.01, (100.0, 300.0)), (-0.02, (250.0, 200.0))])
def test_recovers_alpha_and_foe_with_noise_and_outliers(alpha, foe, alpha_from):
    p0, p1 = _expanding_points(alpha=alpha, foe=foe)
    fit = fit_expansion(p0, p1, alpha_from=alpha_from)
    assert not fit.degenerate and fit.status is FitStatus.OK
    assert fit.alpha == pytest.approx(alpha, rel=0.03)
    assert fit.foe_x == pytest.approx(foe[0], abs=4.0)
    assert fit.foe_y == pytest.approx(foe[1], abs=4.0)
    # The 20 % gross outliers are rejected, the inliers kept.
    assert not fit.inliers[:30].any() or fit.inliers[:30].mean() < 0.2
    assert fit.inliers[30:].mean() > 0.9
    assert fit.residual_px < 0.4


def test_plain_least_squares_is_the_pseudo_inverse_solution():
    rng = np.random.default_rng(3)
    p0 = rng.uniform(0, 400, (40, 2))
    p1 = p0 + 0.03 * (p0 - [200, 150]) + rng.normal(0, 0.3, (40, 2))
    fit = fit_expansion(p0, p1, robust=False)
    d = p1 - p0
    a = np.zeros((80, 3))
    a[:40, 0], a[:40, 1] = p0[:, 0], -1
    a[40:, 0], a[40:, 2] = p0[:, 1], -1
    alpha, beta, beta_y = np.linalg.pinv(a) @ np.concatenate([d[:, 0], d[:, 1]])
    assert (fit.alpha, fit.beta, fit.beta_y) == pytest.approx((alpha, beta, beta_y), rel=1e-9)
    # Paper's variant: alpha and beta from the x rows only.
    fit_x = fit_expansion(p0, p1, robust=False, alpha_from="x")
    ax = np.column_stack([p0[:, 0], -np.ones(40)])
    alpha_x, beta_x = np.linalg.pinv(ax) @ d[:, 0]
    assert (fit_x.alpha, fit_x.beta) == pytest.approx((alpha_x, beta_x), rel=1e-9)


def test_lateral_drift_is_part_of_the_model():
    # Approach plus sideways drift: an expansion about a shifted FOE.
    rng = np.random.default_rng(1)
    p0 = rng.uniform(0, 500, (100, 2))
    p1 = 1.02 * p0 + np.array([7.0, -2.0])
    fit = fit_expansion(p0, p1)
    assert fit.alpha == pytest.approx(0.02, abs=1e-9)
    assert fit.translation_px == pytest.approx((7.0, -2.0), abs=1e-6)
    assert fit.foe_x == pytest.approx(-7.0 / 0.02, rel=1e-6)
    assert propagate_points(p0, fit) == pytest.approx(p1, abs=1e-6)


def test_degenerate_cases_are_flagged_not_silent():
    rng = np.random.default_rng(2)
    p0 = rng.uniform(0, 300, (60, 2))

    few = fit_expansion(p0[:2], p0[:2] * 1.1)
    assert few.degenerate and few.status is FitStatus.TOO_FEW_POINTS and "too few" in few.reason
    assert np.isnan(few.alpha) and not few.usable

    still = fit_expansion(p0, p0 + rng.normal(0, 0.005, p0.shape))
    assert still.degenerate and still.status is FitStatus.NO_MOTION and "no motion" in still.reason
    assert still.usable  # an identity is a valid model

    shifted = fit_expansion(p0, p0 + [3.0, 1.0] + rng.normal(0, 0.1, p0.shape))
    assert shifted.degenerate and shifted.status is FitStatus.NO_EXPANSION
    assert np.isnan(shifted.foe_x) and "infinity" in shifted.reason
    assert shifted.translation_px == pytest.approx((3.0, 1.0), abs=0.05)

    clump = np.full((10, 2), 50.0) + rng.normal(0, 0.01, (10, 2))
    tight = fit_expansion(clump, clump * 1.05)
    assert tight.degenerate and tight.status is FitStatus.SMALL_SPREAD


def test_fit_rejects_malformed_input():
    with pytest.raises(InvalidInputError, match="same number"):
        fit_expansion(np.zeros((5, 2)), np.zeros((4, 2)))
    with pytest.raises(InvalidInputError, match=r"\(N, 2\)"):
        fit_expansion(np.zeros((5, 3)), np.zeros((5, 3)))
    with pytest.raises(InvalidInputError, match="NaN"):
        fit_expansion(np.full((5, 2), np.nan), np.zeros((5, 2)))
    degenerate = fit_expansion(np.zeros((1, 2)), np.zeros((1, 2)))
    with pytest.raises(InvalidInputError, match="degenerate"):
        propagate_points(np.zeros((3, 2)), degenerate)


def test_propagate_mask_matches_the_model():
    p0 = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 100.0], [100.0, 100.0]])
    fit = fit_expansion(p0, 1.1 * (p0 - 50) + 50 + [5, 0], robust=False)
    mask = np.zeros((120, 160), bool)
    mask[40:61, 40:61] = True  # 21 x 21 square centred at (50, 50)
    out = propagate_mask(mask, fit)
    ys, xs = np.nonzero(out)
    assert xs.mean() == pytest.approx(55.0, abs=0.6) and ys.mean() == pytest.approx(50.0, abs=0.6)
    assert out.sum() == pytest.approx(1.21 * mask.sum(), rel=0.1)
