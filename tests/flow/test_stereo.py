"""Flow against stereo disparity (flow x = -d), depth edges and edge precision/recall, on known data."""

import numpy as np
import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.flow.accuracy import (
    depth_edges,
    disparity_flow,
    edge_precision_recall,
    edge_tolerance_px,
    fill_unknown_disparity,
    load_stereo_motorcycle,
    stereo_epe,
)
from gapflyt.flow.backends import compute_flow


def test_disparity_flow_sign_and_invalid_pixels():
    d = np.array([[2.0, 0.0, np.inf, 1.0], [np.nan, 3.0, 1.0, 1.5]], np.float32)
    flow, valid = disparity_flow(d)
    # Column 0 with d = 2 would match column -2 of the right image: outside, not valid.
    assert valid.tolist() == [[False, True, False, True], [False, False, True, True]]
    assert flow[0, 3].tolist() == [-1.0, 0.0] and flow[1, 3].tolist() == [-1.5, 0.0]
    assert np.all(np.isnan(flow[~valid]))
    with pytest.raises(InvalidInputError, match=">= 0"):
        disparity_flow(-d)


def test_a_right_image_shifted_left_is_flow_minus_disparity():
    rng = np.random.default_rng(0)
    left = (rng.random((96, 160)) * 255).astype(np.uint8)
    left = np.ascontiguousarray(np.repeat(np.repeat(left, 2, 0), 2, 1)[:96, :160])
    shift = 6
    right = np.roll(left, -shift, axis=1)  # the point at column x of the left image is at x - 6
    truth, valid = disparity_flow(np.full(left.shape, shift, np.float32))
    flow = compute_flow(left, right, "dis-medium")
    inner = valid.copy()
    inner[:, :12] = inner[:, -12:] = False
    inner[:8] = inner[-8:] = False
    assert np.median(np.abs(flow[inner] - truth[inner])) < 0.2


@pytest.mark.slow
def test_dis_on_the_real_middlebury_pair_matches_its_disparity():
    pair = load_stereo_motorcycle().downscaled(4)  # 185 x 125, disparities 2-15 px
    row = stereo_epe(pair, ["dis-medium"])[0]
    assert row["epe_px"] < 2.0 and row["bad_3px"] < 0.2
    truth, valid = disparity_flow(pair.disparity)
    flow = compute_flow(pair.left, pair.right, "dis-medium")
    wrong_sign = np.hypot(flow[valid][:, 0] + truth[valid][:, 0], flow[valid][:, 1]).mean()
    assert wrong_sign > 5 * row["epe_px"]


def test_unknown_runs_take_the_farther_end():
    d = np.array([[30.0, 30.0, np.inf, np.inf, 10.0, 10.0], [np.inf, 5.0, 5.0, 5.0, 5.0, np.inf]])
    filled = fill_unknown_disparity(d)
    assert filled[0].tolist() == [30, 30, 10, 10, 10, 10]
    assert filled[1].tolist() == [5, 5, 5, 5, 5, 5]


def test_depth_edges_sit_on_the_foreground_side_of_an_occlusion():
    d = np.full((5, 10), 10.0)
    d[:, :4] = 30.0  # foreground on the left
    d[:, 4:6] = np.inf  # background occluded beside it
    edges = depth_edges(d, jump=0.5)
    assert edges[:, 3].all() and edges[:, 4].all()
    assert not edges[:, :3].any() and not edges[:, 5:].any()


def test_edge_precision_recall_with_known_offsets():
    truth = np.zeros((40, 40), bool)
    truth[:, 20] = True
    shifted = np.roll(truth, 2, axis=1)
    assert edge_precision_recall(shifted, truth, 2.5) == (1.0, 1.0)
    assert edge_precision_recall(shifted, truth, 1.5) == (0.0, 0.0)
    spurious = shifted.copy()
    spurious[:, 5] = True
    precision, recall = edge_precision_recall(spurious, truth, 2.5)
    assert precision == 0.5 and recall == 1.0
    half = truth.copy()
    half[20:] = False
    assert edge_precision_recall(half, truth, 0.5) == (1.0, 0.5)
    assert np.isnan(edge_precision_recall(np.zeros_like(truth), truth, 1.0)[0])
    assert edge_tolerance_px((500, 741)) == pytest.approx(0.005 * np.hypot(500, 741))
