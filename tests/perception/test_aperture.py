"""The aperture tensor: stripes, isotropic and blank textures, and inverse depth read in its metric."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gapflyt.perception.aperture import aperture_tensor
from gapflyt.perception.parallax import estimate_translation, inverse_depth_from_flows


def _stripes(h, w, angle_rad, period_px=9.0):
    """A sinusoidal grating whose gradient points along `angle_rad`, uint8 (h, w)."""
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    phase = (xs * np.cos(angle_rad) + ys * np.sin(angle_rad)) * 2 * np.pi / period_px
    return (127 + 100 * np.sin(phase)).astype(np.uint8)


@settings(max_examples=15, deadline=None)
@given(st.floats(0.0, np.pi))
def test_stripes_give_the_projector_on_their_gradient(angle):
    t = aperture_tensor(_stripes(64, 96, angle), sigma_px=3.0)
    inner = (slice(10, -10), slice(10, -10))
    n = np.array([np.cos(angle), np.sin(angle)])
    # T̂ ≈ 2 n nᵀ (up to the floor ε): the gradient direction has nearly all the weight.
    assert np.median(t.quadratic(n[0], n[1])[inner]) > 1.6
    assert np.median(t.quadratic(-n[1], n[0])[inner]) < 0.4
    assert np.median(t.isotropy()[inner]) < 0.2


def test_noise_and_blank_are_isotropic():
    rng = np.random.default_rng(1)
    noise = (rng.random((64, 96)) * 255).astype(np.uint8)
    t = aperture_tensor(noise, sigma_px=3.0)
    assert np.median(t.isotropy()) > 0.7
    blank = np.full((64, 96), 90, np.uint8)
    blank[:, :48] = rng.integers(0, 255, (64, 48))  # texture elsewhere sets ε
    tb = aperture_tensor(blank, sigma_px=3.0)
    assert np.allclose(tb.xx[:, 70:] + tb.yy[:, 70:], 2.0, atol=1e-4)
    assert np.median(tb.isotropy()[:, 70:]) > 0.95


def test_flow_along_the_stripes_does_not_change_the_inverse_depth():
    """DIS's free guess along the stripes (the aperture problem) is ignored in the tensor's metric."""
    h, w = 64, 96
    ref = _stripes(h, w, np.pi / 2)  # horizontal stripes: gradient along y
    inv = np.full((h, w), 1.0)
    inv[20:44, 30:66] = 0.5  # a far region
    flow = np.zeros((h, w, 2), np.float32)
    # A scan at 30° from the stripes' normal: the flow across them measures
    # depth, the flow along them is the method's guess (here: a third wrong).
    flow[..., 0] = 3.0 * inv
    flow[..., 1] = 5.2 * inv
    rng = np.random.default_rng(2)
    flow[..., 0] += rng.uniform(-15, 15, (h, w)) * (rng.random((h, w)) < 0.3)
    inner = (slice(6, -6), slice(6, -6))

    def errors(rho):
        ratio = (rho / inv)[inner]
        err = np.abs(ratio / np.median(ratio) - 1)
        return err.mean(), err.max()

    tensor = aperture_tensor(ref, sigma_px=3.0)
    # The ε floor leaves the flow along the stripes a weight of ε/(1+ε): ~1/6
    # at the default floor, 1/100 at a floor of 1 %.
    mean_err, max_err = errors(inverse_depth_from_flows([flow], tensor=tensor)[0])
    assert mean_err < 0.05 and max_err < 0.35
    mean_fine, max_fine = errors(inverse_depth_from_flows([flow], tensor=aperture_tensor(ref, 3.0, 0.01))[0])
    assert mean_fine < 0.005 and max_fine < 0.05
    plain_mean, plain_max = errors(inverse_depth_from_flows([flow], tensor=tensor, aperture_metric=False)[0])
    # In the Euclidean metric the epipolar weight draws the guesses to the wall's
    # depth (test_parallax): right on the wall, wrong in the far region (before
    # it, the guesses read as depth: mean error above 0.15, largest above 1).
    assert mean_fine < plain_mean < 0.1 and plain_max > 0.3


def test_translation_fit_ignores_long_wrong_matches():
    """A third of the vectors replaced by long matches along x do not pull the fit to a false FOE."""
    h, w = 96, 144
    flow = np.zeros((h, w, 2), np.float32)
    flow[..., 1] = 20.0  # a lateral scan along y
    rng = np.random.default_rng(3)
    bad = rng.random((h, w)) < 0.33
    flow[..., 0][bad] = rng.uniform(10, 60, bad.sum())
    est = estimate_translation(flow)
    assert abs(est.direction[1]) > 0.99
    assert abs(est.direction[2]) < 0.05
