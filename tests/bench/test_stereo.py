"""Ξ's contour edges on the real Middlebury pair fall on its depth edges far above chance."""

import cv2
import numpy as np
import pytest

from gapflyt.bench.stereo import xi_edge_map, xi_edge_scores
from gapflyt.errors import InvalidInputError
from gapflyt.flow.accuracy import depth_edges, edge_tolerance_px, load_stereo_motorcycle


@pytest.mark.slow
def test_xi_edges_beat_chance_on_the_middlebury_pair():
    pair = load_stereo_motorcycle().downscaled(4)
    scores = xi_edge_scores(pair)
    truth = depth_edges(pair.disparity)
    tol = edge_tolerance_px(truth.shape)
    # Precision of edges drawn at random: the share of pixels within tol of a true edge.
    chance = float(np.mean(cv2.distanceTransform((~truth).astype(np.uint8), cv2.DIST_L2, 5) <= tol))
    assert scores["precision"] > 1.8 * chance
    assert 0.07 < scores["recall"] <= 1.0
    assert scores["best_sweep"]["f"] >= scores["f"]


def test_xi_edge_map_is_thin_and_checked():
    xi = np.zeros((30, 30), np.float32)
    xi[:, 14:17] = [0.5, 1.0, 0.5]
    edges, threshold = xi_edge_map(xi)
    # One pixel wide along the ridge (thinning may shorten it at the image border).
    assert 0 < threshold < 1 and edges[1:-1, 15].all() and not np.delete(edges, 15, axis=1).any()
    with pytest.raises(InvalidInputError):
        xi_edge_map(np.full((4, 4), np.nan))
