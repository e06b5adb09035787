"""The wall-plane correction of the flow: the wall's homography, what a rigid scene behind it can produce."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from gapflyt.perception.wallplane import (
    MIN_GUESSED_SHARE,
    fit_wall_homography,
    guessed_share,
    homography_flow,
    wall_consistent_flow,
    wall_consistent_flows,
)

H, W = 120, 160
#: A gentle projective motion of a plane: shift, a little scale and perspective.
WALL = np.array([[1.02, 0.01, 6.0], [-0.005, 1.02, 3.0], [1e-5, -2e-5, 1.0]])


def _texture(seed=0):
    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.integers(0, 256, (H, W)).astype(np.uint8), (0, 0), 1.2)


def _warp_by(image, flow):
    """The frame whose pixel x + flow(x) shows the reference's pixel x (inverse map, good for smooth flows)."""
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float32)
    return cv2.remap(image, xs - flow[..., 0], ys - flow[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


def test_homography_flow_is_the_mapped_point_less_the_point():
    flow = homography_flow(WALL, (H, W))
    for x, y in ((0, 0), (159, 119), (80, 40)):
        p = WALL @ [x, y, 1.0]
        assert flow[y, x] == pytest.approx([p[0] / p[2] - x, p[1] / p[2] - y], abs=1e-3)


def test_the_wall_is_found_with_a_third_of_the_vectors_wrong():
    rng = np.random.default_rng(1)
    flow = homography_flow(WALL, (H, W))
    wrong = rng.random((H, W)) < 0.35
    flow[wrong] = rng.uniform(-40, 40, (int(wrong.sum()), 2))
    fitted = fit_wall_homography(flow)
    assert np.abs(homography_flow(fitted, (H, W)) - homography_flow(WALL, (H, W))).max() < 0.5
    assert guessed_share(flow, fitted) == pytest.approx(0.35, abs=0.05)
    assert guessed_share(homography_flow(WALL, (H, W)), WALL) == 0.0


def test_no_homography_from_a_flow_that_is_not_finite():
    flow = np.full((H, W, 2), np.nan, np.float32)
    assert fit_wall_homography(flow) is None


def _scene_with_a_gap_and_a_wrong_band():
    """Reference, frame, true flow (the wall, and half of it in a far square), and the dense flow with a
    band of long wrong vectors across the wall."""
    reference = _texture()
    wall = homography_flow(WALL, (H, W))
    gap = np.zeros((H, W), bool)
    gap[40:80, 60:100] = True
    true = np.where(gap[..., None], 0.5 * wall, wall).astype(np.float32)
    frame = _warp_by(reference, true)
    dense = true.copy()
    band = np.zeros((H, W), bool)
    band[5:25, :] = True
    dense[band] = [35.0, -20.0]
    return reference, frame, true, dense, gap, band


def test_wrong_vectors_become_the_walls_and_the_far_side_stays():
    reference, frame, true, dense, gap, band = _scene_with_a_gap_and_a_wrong_band()
    isotropic = np.ones((H, W), np.float32)
    fixed = wall_consistent_flow(reference, frame, dense, isotropic)
    wall = homography_flow(fit_wall_homography(dense), (H, W))
    seen = np.zeros((H, W), bool)
    seen[:, :W - 20] = True  # the frame sees these pixels of the reference (the wall moves ~9 px right)
    assert np.abs(fixed[band & seen] - wall[band & seen]).max() < 0.5  # the guesses are gone
    assert np.array_equal(fixed[gap], dense[gap])  # the far side's parallax is admissible: kept
    assert np.abs(fixed - true)[~band].max() < 0.5


def test_a_vector_that_explains_the_image_clearly_better_than_the_wall_is_kept():
    # An object nearer than the wall moves more than it: inadmissible, but the image says so. The frame
    # is composed: the wall shifted by (6, 3) px, the near square's texture by (12, 6) px over it.
    reference = _texture(2)
    frame = np.roll(reference, (3, 6), axis=(0, 1))
    frame[56:96, 32:72] = reference[50:90, 20:60]
    true = np.zeros((H, W, 2), np.float32)
    true[...] = (6.0, 3.0)
    true[50:90, 20:60] = (12.0, 6.0)
    fixed = wall_consistent_flow(reference, frame, true, np.ones((H, W), np.float32))
    inner = (slice(56, 84), slice(26, 54))  # away from the square's edges, where neither flow explains the image
    assert np.array_equal(fixed[inner], true[inner])
    assert np.abs(fixed[10:40, 80:140] - (6.0, 3.0)).max() < 0.5


def test_on_stripes_the_wall_decides_a_tie():
    # Horizontal stripes: a vector that slides along them explains the image as well as the true one.
    rows = (np.arange(H) // 6 % 2 * 120 + 60).astype(np.uint8)
    reference = np.repeat(rows[:, None], W, axis=1)
    wall = np.zeros((H, W, 2), np.float32)
    wall[..., 1] = 3.0  # the wall moves 3 px down
    frame = _warp_by(reference, wall)
    dense = wall.copy()
    # A slide along the stripes on a tenth of the image: admissible (1.8 px across a 3 px flow), and
    # no inlier of the wall's fit (more than its 1 px threshold away).
    dense[66:78, :, 0] = 1.8
    striped = np.zeros((H, W), np.float32)
    fixed = wall_consistent_flow(reference, frame, dense, striped)
    inner = (slice(69, 75), slice(10, W - 10))
    assert np.abs(fixed[inner] - wall[inner]).max() < 0.5
    # With an isotropic texture the same tie keeps the dense flow.
    kept = wall_consistent_flow(reference, frame, dense, np.ones((H, W), np.float32))
    assert np.array_equal(kept[inner], dense[inner])


def test_frames_whose_flow_follows_the_wall_are_left_as_they_are():
    reference, frame, true, dense, gap, band = _scene_with_a_gap_and_a_wrong_band()
    assert guessed_share(true, fit_wall_homography(true)) < MIN_GUESSED_SHARE
    out = wall_consistent_flows(reference, [frame, frame], [true, dense])
    assert out[0] is true
    assert not np.array_equal(out[1][band], dense[band])


@pytest.mark.slow
def test_a_striped_wood_wall_of_the_shift_suite_keeps_its_gap():
    # Tuning seed 88 (wood over a low-texture far side, N = 5, forward drift): DIS aliases along the
    # planks; without the correction the answer was "gap runs out of the image at the left and right".
    from gapflyt.bench.dataset import score_scene
    from gapflyt.bench.shift import shift_labelled_scene
    from gapflyt.perception.detect import detect_gap
    from gapflyt.sim.shift import SHIFT_TUNING_SEEDS, render_shift_scan

    assert 88 in SHIFT_TUNING_SEEDS
    scan = render_shift_scan(88)
    det = detect_gap(scan.reference, scan.others, max_workers=1)
    assert det.found, det.reason
    row = score_scene(shift_labelled_scene(scan), det.opening, 0).row()
    assert row["coverage"] >= 0.8 and row["outside_fraction"] <= 0.1, row
