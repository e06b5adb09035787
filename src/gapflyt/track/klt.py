"""Shi–Tomasi corners and pyramidal KLT tracking with a forward–backward check.

All pixel sizes default to values that scale with the image (its diagonal, or
the area of the region the corners are sought in), so the same call works on
384x576 frames and on 32x48 ones; each has an explicit ``*_px`` override.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from gapflyt._shared.validation import as_gray_uint8, as_mask, check_same_shape
from gapflyt.errors import InvalidInputError

__all__ = [
    "detect_corners",
    "track_corners",
    "default_window_px",
    "default_pyramid_levels",
]

# KLT window as a fraction of the image diagonal: 9 px at 384x576, small
# enough for a forward+backward pass over ~200 corners to fit a frame's
# budget (see BENCHMARKS.md); never below 5 px.
WINDOW_FRACTION_OF_DIAGONAL = 0.013
MIN_WINDOW_PX = 5
MAX_WINDOW_PX = 31
#: Backward passes of the forward–backward check; see :func:`track_corners`.
FB_MODES = ("independent", "seeded")
#: In fb_mode "seeded", drop tracks whose patch difference exceeds this many
#: times the median over all tracks of the call.
PHOTOMETRIC_GATE = 3.0


def nearest_odd(value: float, lo: int, hi: int) -> int:
    """`value` rounded and clipped to [lo, hi], then made odd (an even result goes up by one).

    Window sides of OpenCV's filters must be odd; with an even `hi` the
    result can be ``hi + 1``.
    """
    k = int(round(value))
    k = max(lo, min(hi, k))
    return k if k % 2 == 1 else k + 1


def default_window_px(shape: tuple[int, int]) -> int:
    """KLT window side (odd, px) for an image of `shape` (H, W)."""
    diag = math.hypot(shape[0], shape[1])
    return nearest_odd(WINDOW_FRACTION_OF_DIAGONAL * diag, MIN_WINDOW_PX, MAX_WINDOW_PX)


def default_pyramid_levels(shape: tuple[int, int], window_px: int) -> int:
    """Pyramid levels so that the coarsest level is still >= 8 windows across (0..4).

    Two levels at 384x576 (9 px window) follow motions of about 20 px per
    frame, more than a 3 % zoom moves a point 300 px from the FOE.
    """
    levels = math.floor(math.log2(max(min(shape) / (8.0 * window_px), 1.0)))
    return int(max(0, min(4, levels)))


def _as_points(points, name: str) -> np.ndarray:
    arr = np.asarray(points, dtype=np.float32)
    if arr.ndim == 3 and arr.shape[1] == 1:
        arr = arr[:, 0, :]
    if arr.size == 0:
        return np.zeros((0, 2), np.float32)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InvalidInputError(f"{name} has shape {arr.shape}, expected (N, 2) pixel coordinates (x, y)")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} contains NaN or infinite coordinates")
    return np.ascontiguousarray(arr)


def detect_corners(
    gray,
    mask,
    max_corners: int = 100,
    min_distance_px: float | None = None,
    quality: float = 0.01,
    block_size_px: int | None = None,
) -> np.ndarray:
    """Shi–Tomasi corners inside a mask.

    Parameters
    ----------
    gray : array_like, shape (H, W) or (H, W, 3)
        Image (converted to 8-bit gray).
    mask : array_like of bool, shape (H, W)
        Where corners may lie.
    max_corners : int
        At most this many corners (strongest first).
    min_distance_px : float, optional
        Least distance between corners, px. Default spreads `max_corners`
        over the mask: ``0.5 * sqrt(area / max_corners)``, at least 1 px.
    quality : float
        Minimum corner response relative to the strongest one in the mask.
    block_size_px : int, optional
        Side of the gradient covariance window, px. Default ``diag / 150``
        rounded to an odd number in [3, 7].

    Returns
    -------
    corners : ndarray of float32, shape (N, 2)
        (x, y) pixels, N <= `max_corners`; N = 0 for an empty mask or a
        textureless region (the caller decides whether that is an error).

    Raises
    ------
    InvalidInputError
        If the image or mask is malformed, their sizes differ, or a parameter
        is out of range.
    """
    g = as_gray_uint8(gray, "gray")
    m = as_mask(mask, "mask", shape=g.shape)
    if int(max_corners) < 1:
        raise InvalidInputError(f"max_corners must be >= 1, got {max_corners}")
    if not 0 < quality < 1:
        raise InvalidInputError(f"quality must lie in (0, 1), got {quality}")
    return _detect(g, m, int(max_corners), min_distance_px, quality, block_size_px)


def _detect(g, m, max_corners, min_distance_px, quality, block_size_px) -> np.ndarray:
    ys, xs = np.nonzero(m.any(axis=1))[0], np.nonzero(m.any(axis=0))[0]
    if len(ys) == 0:
        return np.zeros((0, 2), np.float32)
    area = int(np.count_nonzero(m))
    if min_distance_px is None:
        min_distance_px = max(1.0, 0.5 * math.sqrt(area / max_corners))
    if block_size_px is None:
        block_size_px = nearest_odd(math.hypot(*g.shape) / 150.0, 3, 7)
    # Work on the bounding box of the mask: the eigenvalue image is the cost.
    pad = block_size_px
    y0, y1 = max(0, ys[0] - pad), min(g.shape[0], ys[-1] + pad + 1)
    x0, x1 = max(0, xs[0] - pad), min(g.shape[1], xs[-1] + pad + 1)
    sub = np.ascontiguousarray(g[y0:y1, x0:x1])
    sub_mask = np.ascontiguousarray(m[y0:y1, x0:x1]).view(np.uint8)
    if min(sub.shape) < 3:
        return np.zeros((0, 2), np.float32)
    found = cv2.goodFeaturesToTrack(
        sub, maxCorners=max_corners, qualityLevel=float(quality),
        minDistance=float(min_distance_px), mask=sub_mask, blockSize=int(block_size_px),
    )
    if found is None:
        return np.zeros((0, 2), np.float32)
    pts = found.reshape(-1, 2).astype(np.float32)
    pts += np.array([x0, y0], np.float32)
    return pts


def track_corners(
    gray0,
    gray1,
    points,
    window_px: int | None = None,
    pyramid_levels: int | None = None,
    fb_max_error_px: float = 1.0,
    max_iterations: int = 10,
    fb_mode: str = "independent",
    predicted_points=None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Track points from `gray0` to `gray1` with pyramidal KLT and a forward–backward check.

    Each point is tracked forward, the result tracked back, and the point is
    kept only when it returns within `fb_max_error_px` of where it started
    (GapFlyt used a bidirectional error of 1 px) and stays inside the image.

    Parameters
    ----------
    gray0, gray1 : array_like, shape (H, W) or (H, W, 3)
        Consecutive frames of the same size.
    points : array_like, shape (N, 2)
        (x, y) pixels in `gray0`.
    window_px : int, optional
        Side of the KLT window, px. Default scales with the image diagonal
        (9 px at 384x576, 5 px at 32x48).
    pyramid_levels : int, optional
        Extra pyramid levels (0 = single scale). Default keeps the coarsest
        level at least four windows across.
    fb_max_error_px : float
        Largest forward–backward error accepted, px.
    max_iterations : int
        KLT iterations per pyramid level.
    fb_mode : {"seeded", "independent"}
        How the backward pass runs. "independent" (default) tracks back from
        scratch through the full pyramid (the textbook forward–backward
        check). "seeded" starts the backward pass at the original point
        and refines it on the finest level only, which costs about a third
        of an independent pass (when time is short). Started
        there, LK can stay put even for a wrong track, so this mode also
        gates on appearance: a track whose mean absolute patch difference
        (KLT's error) exceeds ``PHOTOMETRIC_GATE`` (3) times the median over
        all tracks is dropped. That rejects most tracks onto different
        texture, but in tests a few wrong tracks still pass (left to the
        robust FOE fit to remove); use it only when time is short.
    predicted_points : array_like, shape (N, 2), optional
        Where the points are expected in `gray1` (e.g. from the previous
        frame's motion). Both passes then start from the prediction (the
        backward one at the forward result minus the predicted motion, never
        at the original point), and `pyramid_levels` need only cover the
        prediction's error; the backward pass uses one level fewer, since it
        only has to undo the forward pass's correction of the prediction.

    Returns
    -------
    points0_kept : ndarray of float32, shape (M, 2)
        The input points that survived.
    points1 : ndarray of float32, shape (M, 2)
        Their positions in `gray1`.
    keep_mask : ndarray of bool, shape (N,)
        Which input points survived.

    Raises
    ------
    InvalidInputError
        If the images are malformed or of different sizes, or `points` is not (N, 2).
    """
    g0 = as_gray_uint8(gray0, "gray0")
    g1 = as_gray_uint8(gray1, "gray1")
    check_same_shape([g0, g1], ["gray0", "gray1"])
    p0 = _as_points(points, "points")
    _check_klt_options(window_px, pyramid_levels, fb_max_error_px, fb_mode)
    win = default_window_px(g0.shape) if window_px is None else int(window_px)
    levels = default_pyramid_levels(g0.shape, win) if pyramid_levels is None else int(pyramid_levels)
    guess = None if predicted_points is None else _as_prediction(predicted_points, p0)
    return _track(g0, g1, p0, win, levels, float(fb_max_error_px), int(max_iterations), fb_mode, guess)


def _check_klt_options(window_px, pyramid_levels, fb_max_error_px, fb_mode) -> None:
    if window_px is not None and int(window_px) < 3:
        raise InvalidInputError(f"window_px must be >= 3, got {window_px}")
    if pyramid_levels is not None and int(pyramid_levels) < 0:
        raise InvalidInputError(f"pyramid_levels must be >= 0, got {pyramid_levels}")
    if not fb_max_error_px > 0:
        raise InvalidInputError(f"fb_max_error_px must be > 0, got {fb_max_error_px}")
    if fb_mode not in FB_MODES:
        raise InvalidInputError(f'fb_mode must be "seeded" or "independent", got {fb_mode!r}')


def _as_prediction(predicted_points, points: np.ndarray) -> np.ndarray:
    guess = _as_points(predicted_points, "predicted_points")
    if guess.shape != points.shape:
        raise InvalidInputError(
            f"predicted_points has shape {guess.shape}, expected that of points {points.shape}"
        )
    return guess


def _track(g0, g1, p0, win, levels, fb_max, iters, fb_mode="independent", p1_guess=None):
    """KLT forward and backward on the corners' bounding box.

    `p1_guess` (N, 2), when given, is where the points are predicted in `g1`
    (e.g. by the previous frame's motion model). Both passes then start from
    the prediction (the backward pass at ``p1`` minus the predicted motion,
    so it never starts at the answer it is meant to check) and `levels` may
    be smaller: the pyramid only has to bridge the prediction's error.
    """
    n = len(p0)
    if n == 0:
        empty = np.zeros((0, 2), np.float32)
        return empty, empty.copy(), np.zeros(0, bool)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, iters, 0.03)
    h, w = g0.shape
    # Both KLT passes build image pyramids with derivatives, which costs as
    # much as tracking a few hundred corners: restrict them to the corners'
    # bounding box plus the reach of the coarsest pyramid level. (OpenCV's
    # Python binding cannot take prebuilt pyramids, opencv/opencv#4777, so
    # each call builds its own.)
    margin = (win // 2 + 2) * (1 << levels)
    lo, hi = p0.min(axis=0), p0.max(axis=0)
    if p1_guess is not None:
        lo, hi = np.minimum(lo, p1_guess.min(axis=0)), np.maximum(hi, p1_guess.max(axis=0))
    x0 = max(int(lo[0]) - margin, 0)
    y0 = max(int(lo[1]) - margin, 0)
    x1 = min(int(hi[0]) + margin + 2, w)
    y1 = min(int(hi[1]) + margin + 2, h)
    offset = np.array([x0, y0], np.float32)
    a, b = g0[y0:y1, x0:x1], g1[y0:y1, x0:x1]
    p0c = (p0 - offset).reshape(-1, 1, 2)
    if p1_guess is None:
        p1, st1, err1 = cv2.calcOpticalFlowPyrLK(
            a, b, p0c, None, winSize=(win, win), maxLevel=levels, criteria=crit
        )
        predicted_motion = 0.0
    else:
        guess = (np.asarray(p1_guess, np.float32) - offset).reshape(-1, 1, 2)
        predicted_motion = guess - p0c
        p1, st1, err1 = cv2.calcOpticalFlowPyrLK(
            a, b, p0c, guess.copy(), winSize=(win, win), maxLevel=levels, criteria=crit,
            flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
        )
    photometric_ok = True
    if fb_mode == "seeded":
        p0b, st2, _ = cv2.calcOpticalFlowPyrLK(
            b, a, p1, p0c.copy(), winSize=(win, win), maxLevel=0, criteria=crit,
            flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
        )
        err = err1.ravel()
        photometric_ok = err <= PHOTOMETRIC_GATE * max(float(np.median(err)), 1.0)
    elif p1_guess is None:
        p0b, st2, _ = cv2.calcOpticalFlowPyrLK(
            b, a, p1, None, winSize=(win, win), maxLevel=levels, criteria=crit
        )
    else:
        # The backward pass starts at p1 minus the predicted motion, so its
        # start is off by exactly the forward pass's correction of the
        # prediction: small for a prediction worth using, within reach of a
        # pyramid one level shallower (a point it cannot bring back fails the
        # check and is dropped, never kept wrongly). Building one level less
        # of two pyramids is a noticeable share of the frame's work.
        p0b, st2, _ = cv2.calcOpticalFlowPyrLK(
            b, a, p1, p1 - predicted_motion, winSize=(win, win), maxLevel=max(0, levels - 1),
            criteria=crit, flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
        )
    fb = (p0b - p0c).reshape(-1, 2)
    p1 = p1.reshape(-1, 2) + offset
    keep = (
        (st1.ravel() & st2.ravel()).astype(bool)
        & (np.einsum("ij,ij->i", fb, fb) <= fb_max * fb_max)
        & photometric_ok
        & (p1 >= 0).all(axis=1)
        & (p1 <= np.array([w - 1, h - 1], np.float32)).all(axis=1)
    )
    return p0[keep], np.ascontiguousarray(p1[keep]), keep
