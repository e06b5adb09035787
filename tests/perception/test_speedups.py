"""The shortcuts taken for speed give NumPy's and OpenCV's own numbers, bit for bit.

Detection's refinement iterates to a fixed point, so a last-bit difference
in a vote can move a contour: each shortcut must reproduce the general
routine exactly, on the inputs detection gives it.
"""

import cv2
import numpy as np
import pytest

from gapflyt.geometry.morphology import signed_distance
from gapflyt.perception.frames import _uint8_percentiles
from gapflyt.perception.orderstats import median_1d, percentile_1d, sampled_median, sampled_percentile
from gapflyt.perception.refine import _signed_distance_near


@pytest.mark.parametrize("seed", range(4))
def test_percentile_is_numpys(seed):
    rng = np.random.default_rng(seed)
    for n in (1, 2, 3, 10, 999, 1536):
        for values in (rng.random(n).astype(np.float32), rng.normal(size=n),
                       rng.integers(0, 4, n).astype(np.float32), (rng.random(n) * 1e-3).astype(np.float32)):
            for q in (0, 10, 37.5, 50, 99.5, 100):
                expected = np.percentile(values, q)
                got = percentile_1d(values, q)
                assert got == expected and np.asarray(got).dtype == np.asarray(expected).dtype, (n, q)


@pytest.mark.parametrize("seed", range(4))
def test_uint8_percentiles_are_numpys(seed):
    rng = np.random.default_rng(seed)
    percents = tuple(range(5, 96, 5))
    for shape in ((1, 2), (3, 7), (96, 140), (40, 33)):
        low = int(rng.integers(0, 200))
        image = rng.integers(low, 256, shape).astype(np.uint8)
        for values in (image, image[:, 1:], np.clip(rng.normal(100, 3, shape), 0, 255).astype(np.uint8)):
            np.testing.assert_array_equal(_uint8_percentiles(values, percents),
                                          np.percentile(values, percents).astype(np.float64))


def test_median_is_numpys():
    rng = np.random.default_rng(0)
    for n in (1, 2, 5, 600, 601, 13824):
        for values in (rng.normal(size=n), rng.random(n).astype(np.float32), rng.integers(0, 3, n).astype(np.float32)):
            expected, got = np.median(values), median_1d(values)
            assert got == expected and np.asarray(got).dtype == np.asarray(expected).dtype, n


def test_image_statistics_are_numpys_on_the_subsample():
    from gapflyt._shared.imaging import STATS_STRIDE

    rng = np.random.default_rng(3)
    for shape in ((1, 1), (2, 3), (192, 288), (97, 145)):
        image = rng.random(shape).astype(np.float32)
        sample = image[::STATS_STRIDE, ::STATS_STRIDE]
        assert sampled_median(image) == float(np.median(sample))
        for q in (0.5, 50, 99.5, 99.7):
            assert sampled_percentile(image, q) == float(np.percentile(sample, q))


def _blobs(rng, h, w):
    mask = np.zeros((h, w), np.uint8)
    for _ in range(int(rng.integers(1, 4))):
        centre = (int(rng.integers(-10, w + 10)), int(rng.integers(-10, h + 10)))
        axes = (int(rng.integers(2, 50)), int(rng.integers(2, 50)))
        cv2.ellipse(mask, centre, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    return mask.astype(bool) & (rng.random((h, w)) > 0.03)


def test_banded_signed_distance_is_the_whole_one_near_the_contour():
    rng = np.random.default_rng(1)
    for _ in range(200):
        mask = _blobs(rng, int(rng.integers(20, 160)), int(rng.integers(20, 160)))
        if not mask.any():
            continue
        reach = int(rng.integers(1, 25))
        whole = signed_distance(mask)
        near, rows, cols = _signed_distance_near(mask, reach)
        for threshold in (-reach, -reach + 0.5, 0.0, reach / 2, reach):
            np.testing.assert_array_equal(near > threshold, whole > threshold)
        close = whole > -(reach + 3)
        # Exact to float rounding (the chamfer sums run over fewer pixels), and a bound beyond.
        np.testing.assert_allclose(near[close], whole[close], rtol=1e-6)
        assert np.all(near[~close] <= -(reach + 3))
        outside = np.ones(mask.shape, bool)
        outside[rows, cols] = False
        assert not (mask & outside).any()


def test_blank_map_near_an_opening_is_the_whole_images():
    from gapflyt.perception.textureless import untrusted_flow, untrusted_flow_near

    rng = np.random.default_rng(2)
    for _ in range(30):
        h, w = int(rng.integers(40, 200)), int(rng.integers(40, 300))
        gray = cv2.GaussianBlur(rng.integers(0, 256, (h, w)).astype(np.uint8), (0, 0), float(rng.uniform(0.5, 3)))
        # Blank patches (a dark or flat far side) of any size, anywhere, the border included.
        for _ in range(3):
            y, x = int(rng.integers(0, h)), int(rng.integers(0, w))
            gray[y:y + int(rng.integers(5, 60)), x:x + int(rng.integers(5, 60))] = int(rng.integers(0, 256))
        mask = _blobs(rng, h, w)
        if not mask.any():
            continue
        diag = float(np.hypot(h, w))
        whole, near = untrusted_flow(gray, diag), untrusted_flow_near(gray, diag, mask)
        ys, xs = np.nonzero(mask)
        zone = (slice(max(0, ys.min() - 3), ys.max() + 4), slice(max(0, xs.min() - 3), xs.max() + 4))
        np.testing.assert_array_equal(near[zone], whole[zone])
