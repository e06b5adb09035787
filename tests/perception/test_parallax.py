"""Translation direction, FOE and relative inverse depth from synthetic flow fields."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gapflyt.perception.parallax import (
    estimate_translation,
    inverse_depth_from_flows,
    photometric_weights,
)


def _translation_flow(h, w, v, inv_depth, scale=None):
    """Exact flow ṗ = ρ·(x V_z − V_x, y V_z − V_y) in the module's centred coordinates."""
    scale = scale or float(np.hypot(h, w))
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    xn, yn = (xs - (w - 1) / 2) / scale, (ys - (h - 1) / 2) / scale
    u = inv_depth * (xn * v[2] - v[0]) * scale
    vv = inv_depth * (yn * v[2] - v[1]) * scale
    return np.dstack([u, vv]).astype(np.float32)


def _two_depth_scene(h=96, w=144):
    inv_depth = np.full((h, w), 0.02)
    inv_depth[30:60, 50:100] = 0.008  # a far region
    return inv_depth


def test_lateral_scan_gives_the_flow_magnitude():
    inv = _two_depth_scene()
    flows = [_translation_flow(96, 144, np.array(v), inv) for v in ([1, 0, 0], [0.7, 0, 0.7 * 0], [-1, -1, 0])]
    rho, reliability, est = inverse_depth_from_flows(flows)
    mags = np.mean([np.hypot(f[..., 0], f[..., 1]) for f in flows], axis=0)
    # Same ratios as the paper's stacked flow magnitude.
    ratio = rho / mags
    assert np.allclose(ratio, ratio.mean(), rtol=1e-3)
    assert np.all(reliability > 0.5)
    for e in est:
        assert e.foe_xy is None or abs(e.foe_xy[0]) > 1e4


def test_forward_motion_foe_is_recovered_and_divided_out():
    inv = _two_depth_scene()
    v = np.array([0.1, -0.05, 1.0])
    flow = _translation_flow(96, 144, v, inv)
    est = estimate_translation(flow)
    scale = np.hypot(96, 144)
    foe_true = (v[0] / v[2] * scale + 143 / 2, v[1] / v[2] * scale + 95 / 2)
    assert est.foe_xy == pytest.approx(foe_true, abs=0.5)
    rho, reliability, _ = inverse_depth_from_flows([flow])
    far = inv < 0.01
    # Away from the FOE, ρ is proportional to the true inverse depth.
    good = reliability > 0.25
    r = rho[good] / inv[good]
    assert np.std(r) / np.mean(r) < 0.02
    assert rho[far & good].mean() < 0.5 * rho[~far & good].mean()


@settings(max_examples=20, deadline=None)
@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(-0.3, 0.3))
def test_translation_direction_matches_up_to_scale(vx, vy, vz):
    v = np.array([vx, vy, vz])
    if np.hypot(vx, vy) < 0.2:
        return
    flow = _translation_flow(48, 64, v, np.full((48, 64), 0.05))
    est = estimate_translation(flow)
    assert abs(abs(np.dot(est.direction, v / np.linalg.norm(v))) - 1.0) < 1e-3


def test_photometric_weights_flag_wrong_flow():
    rng = np.random.default_rng(0)
    ref = (rng.random((64, 96)) * 255).astype(np.uint8)
    frame = np.roll(ref, 3, axis=1)
    good = np.zeros((64, 96, 2), np.float32)
    good[..., 0] = 3.0
    bad = np.zeros_like(good)
    w_good = photometric_weights(ref, frame, good)
    w_bad = photometric_weights(ref, frame, bad)
    assert w_good[:, 8:-8].mean() > 0.95
    assert w_bad[:, 8:-8].mean() < 0.3


@settings(max_examples=15, deadline=None)
@given(st.floats(1.5, 5.0), st.floats(0.0, np.pi))
def test_frames_of_different_baselines_measure_the_same_inverse_depth(ratio, angle):
    """A flat wall stays flat where the long baseline's flow is down-weighted (it left the view there)."""
    h, w = 48, 72
    v = np.array([np.cos(angle), np.sin(angle), 0.0])
    inv = np.full((h, w), 0.05)
    flows = [_translation_flow(h, w, v, inv), _translation_flow(h, w, ratio * v, inv)]
    weights = [np.ones((h, w), np.float32), np.ones((h, w), np.float32)]
    weights[1][:12] = 0.05  # the long baseline's matches failed in a band
    rho, _, _ = inverse_depth_from_flows(flows, weights)
    assert np.abs(rho / np.median(rho) - 1).max() < 1e-3


def test_flow_off_the_epipolar_line_reads_as_the_wall_not_as_far():
    """Along stripes a flow method guesses: vectors across the motion are no evidence of a far surface.

    A wall with a far region; in a band of the wall the flow's component
    along the (horizontal) stripes is replaced by a wrong match pointing back
    and across the diagonal scan, as DIS returns there. Projected on the
    translation field it would read as far (the false "gap runs out of the
    image" of striped walls); the far region, on the epipolar line, keeps
    reading far.
    """
    h, w = 96, 144
    inv = _two_depth_scene(h, w)
    v = np.array([-0.7, -0.7, 0.0])
    flow = _translation_flow(h, w, v, inv)
    wall_flow = float(np.median(flow[..., 1]))
    flow[75:90, :, 0] = -2.0 * wall_flow  # the guess along the stripes, backwards
    rho, _, _ = inverse_depth_from_flows([flow])
    wall = float(np.median(rho[inv > 0.01]))
    assert np.abs(rho[75:90] / wall - 1.0).max() < 0.1
    far = rho[35:55, 55:95] / wall
    assert np.all(far < 0.5)
