"""Shi–Tomasi corners and forward–backward-checked KLT."""

import cv2
import numpy as np
import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.track.klt import (
    default_pyramid_levels,
    default_window_px,
    detect_corners,
    track_corners,
)


def _texture(h=240, w=320, seed=0, sigma=1.5):
    rng = np.random.default_rng(seed)
    n = cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), sigma)
    return cv2.normalize(n, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def test_corners_lie_in_the_mask_and_respect_the_count():
    img = _texture()
    mask = np.zeros(img.shape, bool)
    mask[50:150, 60:200] = True
    pts = detect_corners(img, mask, max_corners=50)
    assert 10 <= len(pts) <= 50 and pts.dtype == np.float32
    assert mask[np.round(pts[:, 1]).astype(int), np.round(pts[:, 0]).astype(int)].all()


def test_no_corners_on_a_plain_image_or_empty_mask():
    plain = np.full((100, 100), 128, np.uint8)
    assert detect_corners(plain, np.ones((100, 100), bool)).shape == (0, 2)
    assert detect_corners(_texture(), np.zeros((240, 320), bool)).shape == (0, 2)


def test_tracks_a_known_shift_and_rejects_inconsistent_points():
    img0 = _texture()
    m = np.float32([[1, 0, 2.5], [0, 1, -1.5]])
    img1 = cv2.warpAffine(img0, m, (320, 240), borderMode=cv2.BORDER_REFLECT)
    pts = detect_corners(img0, np.pad(np.ones((200, 280), bool), 20), max_corners=80)
    # Scramble a quarter of the destination: the corners there cannot be followed.
    img1[:, :80] = _texture(seed=7)[:, :80]
    p0, p1, keep = track_corners(img0, img1, pts)
    assert keep.sum() >= 0.5 * len(pts)
    assert np.abs(p1 - p0 - [2.5, -1.5]).max() < 0.3
    assert not keep[pts[:, 0] < 60].any()
    # The cheaper seeded check keeps the good tracks and most wrong ones out.
    p0, p1, keep = track_corners(img0, img1, pts, fb_mode="seeded")
    err = np.hypot(*(p1 - p0 - [2.5, -1.5]).T)
    assert np.mean(err < 0.3) > 0.9
    assert keep[pts[:, 0] < 60].mean() < 0.5


def test_default_sizes_scale_with_the_image():
    assert default_window_px((384, 576)) == 9 and default_window_px((32, 48)) == 5
    assert default_pyramid_levels((384, 576), 9) == 2
    assert default_pyramid_levels((32, 48), 5) == 0


def test_bad_input():
    img = _texture()
    with pytest.raises(InvalidInputError, match="frame sizes differ"):
        track_corners(img, img[:100], np.zeros((3, 2)))
    with pytest.raises(InvalidInputError, match="mask"):
        detect_corners(img, np.ones((10, 10), bool))
    with pytest.raises(InvalidInputError, match=r"\(N, 2\)"):
        track_corners(img, img, np.zeros((3, 3)))
    assert track_corners(img, img, np.zeros((0, 2)))[2].shape == (0,)


def test_predicted_points_let_a_shallow_pyramid_follow_a_large_shift():
    rng = np.random.default_rng(5)
    img0 = cv2.GaussianBlur(rng.integers(0, 255, (240, 320), dtype=np.uint8), (0, 0), 1.5)
    img1 = np.roll(img0, (3, 14), axis=(0, 1))  # 14 px right, 3 px down
    pts = detect_corners(img0, np.pad(np.ones((160, 220), bool), ((40, 40), (30, 70))), max_corners=60)
    guess = pts + np.float32([13.0, 2.0])  # a prediction 1.4 px off
    p0, p1, keep = track_corners(img0, img1, pts, pyramid_levels=0, predicted_points=guess)
    assert keep.mean() > 0.9
    assert np.abs(p1 - p0 - [14, 3]).max() < 0.1
    _, _, keep_blind = track_corners(img0, img1, pts, pyramid_levels=0)
    assert keep_blind.mean() < 0.5  # without the prediction one level cannot bridge 14 px
    with pytest.raises(InvalidInputError, match="predicted_points"):
        track_corners(img0, img1, pts, predicted_points=guess[:5])
