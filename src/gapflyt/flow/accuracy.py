"""Accuracy of flow backends against ground truth.

:func:`endpoint_error` is the standard average endpoint error (EPE);
:func:`flyingchairs_epe` runs backends over FlyingChairs pairs (Dosovitskiy
et al., ICCV 2015) stored as ``pairN_img0.ppm``, ``pairN_img1.ppm`` and
``pairN_flow.flo``.
"""

from __future__ import annotations

import os
import re
import time
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from gapflyt._shared.validation import as_mask
from gapflyt.errors import InvalidInputError
from gapflyt.flow.backends import available_methods, compute_flow, get_backend
from gapflyt.flow.io import UNKNOWN_FLOW_THRESHOLD, read_flo

__all__ = ["endpoint_error", "flyingchairs_epe"]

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
