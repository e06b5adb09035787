"""The scan's input stage: channel-symmetric gray and the dominant shifts it measures."""

import itertools

import cv2
import numpy as np
import pytest

from gapflyt.perception.frames import as_scan_image, channel_mean_gray, prepare_scan


def test_colour_gray_is_the_floor_of_the_channel_mean_for_every_sum():
    pairs = np.array(list(itertools.product(range(256), repeat=2)), dtype=np.uint8).reshape(256, 256, 2)
    for third in (0, 1, 127, 254, 255):
        image = np.dstack([pairs, np.full((256, 256), third, np.uint8)])
        gray, colour = as_scan_image(image, "frame")
        assert np.array_equal(gray, channel_mean_gray(cv2.split(image)))
        expected = (image.astype(np.int32).sum(axis=2) // 3).astype(np.uint8)
        assert np.array_equal(gray, expected)
        assert np.array_equal(colour, image)
        assert np.array_equal(as_scan_image(image[..., ::-1], "frame")[0], gray)  # BGR alike


def test_prepare_scan_measures_each_frames_shift():
    rng = np.random.default_rng(4)
    big = cv2.resize(rng.random((60, 80)).astype(np.float32), (400, 300), interpolation=cv2.INTER_CUBIC)
    big = (big.clip(0, 1) * 255).astype(np.uint8)
    ref = big[40:232, 40:328]
    frames = [big[40 + dy:232 + dy, 40 + dx:328 + dx] for dx, dy in ((6, 0), (12, 3), (-10, -4))]
    scan = prepare_scan(ref, frames, min_texture=2.0, analysis_short_side_px=192, flow_at_analysis_size=False)
    # Content moves opposite to the crop: the shift of frame k is (-dx, -dy), to a pixel or two.
    assert scan.shifts_px == pytest.approx(np.array([[-6, 0], [-12, -3], [10, 4]]), abs=2.0)
