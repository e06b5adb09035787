"""NumPy's median and percentile, bit for bit, at a fraction of their cost.

Detection reads a dozen medians and percentiles of whole images per scan
(the depth proxy's normalisation, the field's typical strength, the tensor's
floor, each frame's motion, the candidates' levels). ``np.median`` of an
even number of values partitions for the two middle order statistics at
once, which NumPy does several times slower than for one (136 µs against
19 µs on the 13 824 samples of a 192×288 image); the lower one is the
largest of the values below the upper one. The results are NumPy's own: the
same order statistics, averaged or interpolated in the array's precision by
the same operations (the refinement iterates to a fixed point, so a last-bit
difference could move a contour).

Inputs are 1-D arrays of finite floats (NumPy's NaN handling is not
repeated). :func:`sampled_median` and :func:`sampled_percentile` are the
project's only image-statistics helpers: they read every ``STATS_STRIDE``-th
pixel in each direction.
"""

from __future__ import annotations

import numpy as np

from gapflyt._shared.imaging import STATS_STRIDE

__all__ = ["median_1d", "percentile_1d", "sampled_median", "sampled_percentile"]


def _two_order_statistics(values: np.ndarray, upper: int):
    """(the (upper − 1)-th, the upper-th) smallest of `values` (0-based), by one partition."""
    part = np.partition(values, upper)
    return part[:upper].max(), part[upper]


def median_1d(values: np.ndarray):
    """``np.median(values)`` of a 1-D array of finite floats, the same number (a NumPy scalar of its dtype)."""
    n = values.size
    k = n // 2
    if n % 2:
        return np.partition(values, k)[k]
    low, high = _two_order_statistics(values, k)
    # NumPy averages the two middle values with np.mean, in the array's precision.
    return np.mean(np.array([low, high], dtype=values.dtype))


def percentile_1d(values: np.ndarray, q: float):
    """``np.percentile(values, q)`` of a 1-D array of finite floats, the same number.

    NumPy's default (linear) method: the order statistics around the virtual
    index ``(n − 1)·q/100``, interpolated in the array's precision.
    """
    n = values.size
    virtual = (n - 1) * (q / 100)
    below = np.floor(virtual)
    if virtual >= n - 1:
        low = high = np.partition(values, n - 1)[n - 1]
    else:
        low, high = _two_order_statistics(values, int(below) + 1)
    t = float(virtual - below)
    step = high - low
    # NumPy's lerp: from the upper end when t >= 0.5.
    return high - step * (1 - t) if t >= 0.5 else low + step * t


def sampled_median(image: np.ndarray) -> float:
    """``np.median`` of every ``STATS_STRIDE``-th pixel of a finite float `image` in each direction, the same number."""
    return float(median_1d(image[::STATS_STRIDE, ::STATS_STRIDE].ravel()))


def sampled_percentile(image: np.ndarray, q: float) -> float:
    """``np.percentile(q)`` of every ``STATS_STRIDE``-th pixel of a finite float `image`, the same number."""
    return float(percentile_1d(image[::STATS_STRIDE, ::STATS_STRIDE].ravel(), q))
