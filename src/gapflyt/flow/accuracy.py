"""Accuracy of flow backends against ground truth.

:func:`endpoint_error` is the standard average endpoint error (EPE);
:func:`flyingchairs_epe` runs backends over FlyingChairs pairs (Dosovitskiy
et al., ICCV 2015) stored as ``pairN_img0.ppm``, ``pairN_img1.ppm`` and
``pairN_flow.flo``.

A rectified stereo pair is a purely lateral scan with N = 1, and its
disparity is exact ground truth for the flow: a point at column ``x`` of the
left image is at ``x - d`` in the right one, so the left-to-right flow is
``(-d, 0)`` (:func:`disparity_flow`). :func:`stereo_epe` measures backends on
the real Middlebury pair that scikit-image ships
(``skimage.data.stereo_motorcycle``, Scharstein et al., GCPR 2014);
:func:`depth_edges` and :func:`edge_precision_recall` judge an edge map
against the disparity's depth discontinuities.
"""

from __future__ import annotations

import os
import re
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from gapflyt._shared.validation import as_mask, check_integer
from gapflyt.errors import InvalidInputError
from gapflyt.flow.backends import available_methods, compute_flow, get_backend
from gapflyt.flow.io import UNKNOWN_FLOW_THRESHOLD, read_flo

__all__ = [
    "DEPTH_EDGE_JUMP", "EDGE_TOLERANCE", "STEREO_SLOW_METHODS", "StereoPair", "depth_edges", "disparity_flow",
    "edge_precision_recall", "edge_tolerance_px", "endpoint_error", "fill_unknown_disparity", "flyingchairs_epe",
    "load_stereo_motorcycle",
    "stereo_epe",
]

#: A depth edge: neighbouring disparities that differ by more than this
#: fraction of the pair's median disparity (about 3 px on the motorcycle pair).
DEPTH_EDGE_JUMP = 0.1
#: Edge matching tolerance, fraction of the image diagonal (4.5 px at 741×500).
EDGE_TOLERANCE = 0.005
#: Backends left out of :func:`stereo_epe` unless named: TV-L1 takes about
#: three minutes on the 741×500 pair on two cores.
STEREO_SLOW_METHODS = ("tvl1",)

_PAIR_PATTERN = re.compile(r"^(pair\d+)_img0\.ppm$")


def _as_flow(flow, name: str) -> np.ndarray:
    arr = np.asarray(flow)
    if arr.dtype == object or not np.issubdtype(arr.dtype, np.number):
        raise InvalidInputError(f"{name} has dtype {arr.dtype}, expected a numeric array")
    if arr.ndim != 3 or arr.shape[2] != 2 or arr.size == 0:
        raise InvalidInputError(f"{name} has shape {arr.shape}, expected a non-empty (H, W, 2) array")
    return arr.astype(np.float64, copy=False)


def endpoint_error(flow, gt_flow, valid=None) -> float:
    """Mean endpoint error between an estimated and a ground-truth flow.

    Parameters
    ----------
    flow : array_like, shape (H, W, 2)
        Estimated flow in pixels (dx, dy).
    gt_flow : array_like, shape (H, W, 2)
        Ground-truth flow in pixels. Pixels with a non-finite component or
        one above 1e9 in magnitude (Middlebury's unknown-flow marker) are
        ignored.
    valid : array_like of bool, shape (H, W), optional
        Pixels to evaluate (nonzero = evaluate), e.g. a non-occlusion mask.
        Combined with the unknown-flow test on `gt_flow`.

    Returns
    -------
    epe : float
        Mean over evaluated pixels of ``||flow - gt_flow||_2``, in pixels.

    Raises
    ------
    InvalidInputError
        If the shapes are wrong or differ, `flow` is not finite at an
        evaluated pixel, or no pixel is left to evaluate.
    """
    estimate = _as_flow(flow, "flow")
    truth = _as_flow(gt_flow, "gt_flow")
    if estimate.shape != truth.shape:
        raise InvalidInputError(
            f"flow has shape {estimate.shape} but gt_flow has shape {truth.shape}"
        )
    known = np.all(np.isfinite(truth) & (np.abs(truth) <= UNKNOWN_FLOW_THRESHOLD), axis=2)
    if valid is not None:
        known &= as_mask(valid, "valid", shape=truth.shape[:2])
    if not known.any():
        raise InvalidInputError("no pixel with known ground-truth flow to evaluate")
    difference = estimate[known] - truth[known]
    if not np.all(np.isfinite(difference)):
        raise InvalidInputError("flow contains NaN or infinite values at evaluated pixels")
    return float(np.mean(np.hypot(difference[:, 0], difference[:, 1])))


def _read_rgb(path: Path) -> np.ndarray:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise InvalidInputError(f"cannot read image {str(path)!r} (missing or not an image)")
    # compute_flow takes RGB (its gray conversion uses RGB luma weights).
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _find_pairs(data_dir: Path) -> list[str]:
    if not data_dir.is_dir():
        raise InvalidInputError(f"FlyingChairs folder {str(data_dir)!r} does not exist")
    names = [m.group(1) for p in data_dir.iterdir() if (m := _PAIR_PATTERN.match(p.name))]
    if not names:
        raise InvalidInputError(
            f"no FlyingChairs pairs (pairN_img0.ppm, pairN_img1.ppm, pairN_flow.flo) "
            f"in {str(data_dir)!r}"
        )
    names.sort(key=lambda n: int(n[4:]))
    for name in names:
        for suffix in ("_img1.ppm", "_flow.flo"):
            if not (data_dir / f"{name}{suffix}").is_file():
                raise InvalidInputError(
                    f"FlyingChairs pair {name!r} in {str(data_dir)!r} lacks {name}{suffix}"
                )
    return names


def flyingchairs_epe(
    data_dir: str | os.PathLike, methods: Sequence | None = None
) -> list[dict]:
    """Endpoint error and run time of flow methods on FlyingChairs pairs.

    Parameters
    ----------
    data_dir : str or os.PathLike
        Folder with ``pairN_img0.ppm``, ``pairN_img1.ppm`` and
        ``pairN_flow.flo`` for one or more N.
    methods : sequence of str or backend objects, optional
        Methods to evaluate, as accepted by
        :func:`~gapflyt.flow.compute_flow`. Default: every method in
        :func:`~gapflyt.flow.available_methods` (``tvl1`` is by far the
        slowest).

    Returns
    -------
    rows : list of dict
        One row per (method, pair), methods in the given order and pairs by
        N, with keys ``"method"`` (str), ``"pair"`` (str, e.g. ``"pair0"``),
        ``"epe_px"`` (float, mean endpoint error in pixels) and ``"ms"``
        (float, wall time of the :func:`compute_flow` call in milliseconds;
        the backend is created beforehand so setup cost is excluded).

    Raises
    ------
    InvalidInputError
        If `data_dir` is missing, holds no pairs, a pair is incomplete or a
        file is unreadable.
    UnknownBackendError
        If a method is unknown or unavailable.
    """
    data_dir = Path(data_dir)
    pairs = _find_pairs(data_dir)
    if methods is None:
        methods = available_methods()
    elif isinstance(methods, str):
        methods = [methods]

    samples = []
    for name in pairs:
        samples.append((
            name,
            _read_rgb(data_dir / f"{name}_img0.ppm"),
            _read_rgb(data_dir / f"{name}_img1.ppm"),
            read_flo(data_dir / f"{name}_flow.flo"),
        ))

    rows = []
    for method in methods:
        if isinstance(method, str):
            get_backend(method)  # create (and cache) before timing
            label = method
        else:
            label = str(getattr(method, "name", type(method).__name__))
        for name, image0, image1, gt_flow in samples:
            start = time.perf_counter()
            flow = compute_flow(image0, image1, method=method)
            elapsed_ms = (time.perf_counter() - start) * 1e3
            rows.append({
                "method": label,
                "pair": name,
                "epe_px": endpoint_error(flow, gt_flow),
                "ms": elapsed_ms,
            })
    return rows


@dataclass(frozen=True, eq=False)
class StereoPair:
    """A rectified stereo pair with its left-image disparity.

    Attributes
    ----------
    left, right : ndarray of uint8, shape (H, W, 3)
        RGB images.
    disparity : ndarray of float32, shape (H, W)
        Left-image disparity, pixels (the match of left column ``x`` is right
        column ``x - d``); inf or NaN where unknown (occluded).
    name : str
    """

    left: np.ndarray
    right: np.ndarray
    disparity: np.ndarray
    name: str = "stereo"

    def cropped(self, rows: slice, cols: slice) -> "StereoPair":
        """The pair cut to `rows` × `cols` (disparities are unchanged by a crop of both images)."""
        return StereoPair(self.left[rows, cols], self.right[rows, cols], self.disparity[rows, cols],
                          f"{self.name}[{rows.start}:{rows.stop},{cols.start}:{cols.stop}]")

    def downscaled(self, factor: int) -> "StereoPair":
        """The pair `factor` times smaller: images area-averaged, disparity sampled at block centres and divided.

        Keeps the motion as large relative to the image as in the full pair
        (a crop would not), for fast checks.
        """
        factor = check_integer(factor, "factor", minimum=1)
        h, w = self.disparity.shape
        size = (w // factor, h // factor)
        if min(size) < 8:
            raise InvalidInputError(f"downscaling {w}x{h} by {factor} leaves fewer than 8 pixels a side")
        left, right = (cv2.resize(im, size, interpolation=cv2.INTER_AREA) for im in (self.left, self.right))
        c = factor // 2
        disparity = self.disparity[c::factor, c::factor][:size[1], :size[0]] / np.float32(factor)
        return StereoPair(left, right, np.ascontiguousarray(disparity), f"{self.name}/{factor}")


def load_stereo_motorcycle() -> StereoPair:
    """The Middlebury 2014 "Motorcycle" pair shipped with scikit-image (741×500, exact disparity)."""
    import skimage.data

    left, right, disparity = skimage.data.stereo_motorcycle()
    return StereoPair(left, right, disparity.astype(np.float32), "middlebury-motorcycle")


def disparity_flow(disparity) -> tuple[np.ndarray, np.ndarray]:
    """Left-to-right flow of a rectified pair, and where it is known.

    Parameters
    ----------
    disparity : array_like, shape (H, W)
        Left-image disparity, pixels (>= 0); inf or NaN where unknown.

    Returns
    -------
    flow : ndarray of float32, shape (H, W, 2)
        ``(-d, 0)``; NaN where unknown.
    valid : ndarray of bool, shape (H, W)
        Finite disparity whose match ``x - d`` lies inside the right image.

    Raises
    ------
    InvalidInputError
        If `disparity` is not a 2-D numeric array or has negative values.
    """
    d = np.asarray(disparity)
    if d.ndim != 2 or d.size == 0 or not np.issubdtype(d.dtype, np.number):
        raise InvalidInputError(f"disparity must be a non-empty numeric (H, W) array, got shape {d.shape}")
    d = d.astype(np.float32)
    finite = np.isfinite(d)
    if np.any(d[finite] < 0):
        raise InvalidInputError("disparity must be >= 0 (left-image disparity: the match is at x - d)")
    cols = np.arange(d.shape[1], dtype=np.float32)[None, :]
    with np.errstate(invalid="ignore"):
        valid = finite & (cols - d >= -0.5)
    flow = np.stack([np.where(valid, -d, np.nan), np.where(valid, 0.0, np.nan)], axis=-1).astype(np.float32)
    return flow, valid


def stereo_epe(pair: StereoPair | None = None, methods: Sequence | None = None) -> list[dict]:
    """End-point error of flow backends on a stereo pair against its disparity.

    Parameters
    ----------
    pair : StereoPair, optional
        Default :func:`load_stereo_motorcycle`.
    methods : sequence of str, optional
        Default: every available method but :data:`STEREO_SLOW_METHODS`.

    Returns
    -------
    rows : list of dict
        One per method: ``method``, ``pair``, ``epe_px`` (mean over the
        pixels with known disparity), ``bad_3px`` (share of those with an
        error above 3 px), ``valid_px``, ``ms`` (the :func:`compute_flow` call).
    """
    pair = pair if pair is not None else load_stereo_motorcycle()
    if not isinstance(pair, StereoPair):
        raise InvalidInputError(f"pair must be a StereoPair, got {type(pair).__name__}")
    if methods is None:
        methods = [m for m in available_methods() if m not in STEREO_SLOW_METHODS]
    truth, valid = disparity_flow(pair.disparity)
    rows = []
    for method in methods:
        get_backend(method)  # create (and cache) before timing
        start = time.perf_counter()
        flow = compute_flow(pair.left, pair.right, method=method)
        elapsed_ms = (time.perf_counter() - start) * 1e3
        err = np.hypot(*(flow[valid] - truth[valid]).T)
        rows.append({"method": method, "pair": pair.name, "epe_px": endpoint_error(flow, truth, valid),
                     "bad_3px": float(np.mean(err > 3.0)), "valid_px": int(valid.sum()), "ms": elapsed_ms})
    return rows


def fill_unknown_disparity(disparity) -> np.ndarray:
    """Unknown disparities filled, along each row, with the smaller of the two known ends of their run.

    Unknown pixels of a stereo pair are mostly occluded background beside a
    foreground edge; the smaller (farther) end is that background, so the
    filled map keeps the depth step at the foreground edge. Runs that reach
    the row's end take the one known end; rows with none stay NaN.
    """
    d = np.asarray(disparity, dtype=np.float64)
    known = np.isfinite(d)
    cols = np.arange(d.shape[1])[None, :]
    last = np.maximum.accumulate(np.where(known, cols, -1), axis=1)  # last known column at or before
    nxt = np.minimum.accumulate(np.where(known, cols, d.shape[1])[:, ::-1], axis=1)[:, ::-1]  # next known column
    rows = np.arange(d.shape[0])[:, None]
    before = np.where(last >= 0, d[rows, np.clip(last, 0, None)], np.nan)
    after = np.where(nxt < d.shape[1], d[rows, np.clip(nxt, None, d.shape[1] - 1)], np.nan)
    fill = np.fmin(before, after)  # fmin ignores a NaN end
    return np.where(known, d, fill)


def depth_edges(disparity, jump: float = DEPTH_EDGE_JUMP) -> np.ndarray:
    """Depth discontinuities of a disparity map.

    Unknown disparities are first filled by :func:`fill_unknown_disparity`;
    a pixel is a depth edge when its disparity and a 4-neighbour's differ by
    more than `jump` times the median known disparity (both pixels of such a
    pair are marked).

    Parameters
    ----------
    disparity : array_like, shape (H, W)
        inf or NaN where unknown.
    jump : float
        Threshold, fraction of the median known disparity (> 0).

    Returns
    -------
    edges : ndarray of bool, shape (H, W)
    """
    d = np.asarray(disparity, dtype=np.float64)
    known = np.isfinite(d)
    if d.ndim != 2 or not known.any():
        raise InvalidInputError("disparity must be an (H, W) array with some finite values")
    if not (np.isfinite(jump) and jump > 0):
        raise InvalidInputError(f"jump must be a positive fraction, got {jump!r}")
    threshold = jump * float(np.median(d[known]))
    d = fill_unknown_disparity(d)
    edges = np.zeros(d.shape, bool)
    with np.errstate(invalid="ignore"):
        rows = np.abs(d[1:] - d[:-1]) > threshold
        cols = np.abs(d[:, 1:] - d[:, :-1]) > threshold
    edges[1:] |= rows
    edges[:-1] |= rows
    edges[:, 1:] |= cols
    edges[:, :-1] |= cols
    return edges


def edge_tolerance_px(shape, fraction: float = EDGE_TOLERANCE) -> float:
    """Edge matching tolerance of an image of `shape` (H, W): `fraction` of its diagonal, at least 1 px."""
    return max(1.0, fraction * float(np.hypot(*shape[:2])))


def edge_precision_recall(predicted, truth, tolerance_px: float, judged=None) -> tuple[float, float]:
    """Precision and recall of an edge map against true edges, matched within a distance.

    Parameters
    ----------
    predicted, truth : array_like of bool, shape (H, W)
    tolerance_px : float
        A predicted edge pixel is right when a true one lies within this
        Euclidean distance, and a true one is found when a predicted one does.
    judged : array_like of bool, shape (H, W), optional
        Pixels where a predicted edge can be judged (e.g. known disparity);
        predicted pixels farther than `tolerance_px` from it are ignored.

    Returns
    -------
    precision, recall : float
        NaN when there is no predicted (no true) edge pixel to count.
    """
    p = as_mask(predicted, "predicted edges")
    t = as_mask(truth, "true edges", shape=p.shape)
    if not (np.isfinite(tolerance_px) and tolerance_px >= 0):
        raise InvalidInputError(f"tolerance_px must be >= 0, got {tolerance_px!r}")

    def distance_to(mask):
        if not mask.any():
            return np.full(mask.shape, np.inf, np.float32)
        return cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)

    if judged is not None:
        p = p & (distance_to(as_mask(judged, "judged", shape=p.shape)) <= tolerance_px)
    to_truth, to_predicted = distance_to(t), distance_to(p)
    precision = float(np.mean(to_truth[p] <= tolerance_px)) if p.any() else float("nan")
    recall = float(np.mean(to_predicted[t] <= tolerance_px)) if t.any() else float("nan")
    return precision, recall
