"""Real-photo checks of the flow and of TS²P's depth proxy on a Middlebury stereo pair.

A rectified stereo pair is a purely lateral scan with N = 1 whose disparity
is exact: the left-to-right flow is ``(-d, 0)``. :func:`run_stereo_checks`
reports

* the end-point error of each flow backend against it
  (:func:`gapflyt.flow.accuracy.stereo_epe`), and
* how well the contour edges of Ξ (the gradient magnitude of TS²P's depth
  proxy, :func:`gapflyt.perception.detect.detect_gap` on the pair) fall on
  the disparity's depth edges (:func:`gapflyt.flow.accuracy.depth_edges`):
  precision and recall within a tolerance of
  :data:`~gapflyt.flow.accuracy.EDGE_TOLERANCE` of the image diagonal.

Ξ's edge map is the skeleton of ``Ξ > t``. The reported figures use Otsu's
threshold t (no tuning); for reference, the run also gives the threshold of
a sweep over Ξ's percentiles that maximises F, which shows how much of the
gap to perfect edges is the threshold rule's and how much Ξ's own.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gapflyt.errors import InvalidInputError
from gapflyt.flow.accuracy import (
    DEPTH_EDGE_JUMP,
    EDGE_TOLERANCE,
    StereoPair,
    depth_edges,
    edge_precision_recall,
    edge_tolerance_px,
    load_stereo_motorcycle,
    stereo_epe,
)
from gapflyt.perception.detect import DetectionParams, detect_gap

__all__ = ["XI_SWEEP_PERCENTILES", "run_stereo_checks", "xi_edge_map", "xi_edge_scores"]

#: Percentiles of Ξ tried by the reference sweep.
XI_SWEEP_PERCENTILES = (80.0, 85.0, 90.0, 93.0, 95.0, 97.0, 98.0, 99.0)


def xi_edge_map(xi, threshold: float | None = None) -> tuple[np.ndarray, float]:
    """One-pixel-wide contour edges of Ξ: the skeleton of ``Ξ > threshold``.

    Parameters
    ----------
    xi : array_like, shape (H, W)
        Ξ; non-finite values never make edges.
    threshold : float, optional
        Default: Otsu's threshold of the finite values.

    Returns
    -------
    edges : ndarray of bool, shape (H, W)
    threshold : float
    """
    from skimage.filters import threshold_otsu
    from skimage.morphology import thin

    xi = np.asarray(xi, dtype=np.float32)
    finite = np.isfinite(xi)
    if xi.ndim != 2 or finite.sum() < 2:
        raise InvalidInputError("xi must be an (H, W) array with finite values")
    if threshold is None:
        threshold = float(threshold_otsu(xi[finite]))
    return thin(finite & (np.where(finite, xi, -np.inf) > threshold)), float(threshold)


def _f_score(precision: float, recall: float) -> float:
    return 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0


def xi_edge_scores(pair: StereoPair, params: DetectionParams | None = None, *, jump: float = DEPTH_EDGE_JUMP,
                   tolerance: float = EDGE_TOLERANCE) -> dict:
    """Precision and recall of Ξ's contour edges against the pair's depth edges.

    Parameters
    ----------
    pair : StereoPair
        TS²P runs with the left image as reference and the right one as its one scan frame.
    params : DetectionParams, optional
    jump : float
        Depth-edge threshold, fraction of the median disparity (:func:`depth_edges`).
    tolerance : float
        Matching tolerance, fraction of the image diagonal.

    Returns
    -------
    dict
        ``precision``, ``recall``, ``f`` (Otsu threshold), ``threshold``,
        ``tolerance_px``, ``jump``, ``depth_edge_share`` and ``xi_edge_share``
        (shares of the image), ``found`` (whether TS²P also accepted an
        opening, which this pair has none of), ``ms`` (detection) and
        ``best_sweep`` (``percentile``, ``threshold``, ``precision``,
        ``recall``, ``f`` at the sweep's best F).
    """
    truth = depth_edges(pair.disparity, jump)
    tol = edge_tolerance_px(truth.shape, tolerance)
    det = detect_gap(pair.left, [pair.right], params)
    edges, threshold = xi_edge_map(det.xi)
    precision, recall = edge_precision_recall(edges, truth, tol)
    finite = det.xi[np.isfinite(det.xi)]
    sweep = []
    for q in XI_SWEEP_PERCENTILES:
        t = float(np.percentile(finite, q))
        p, r = edge_precision_recall(xi_edge_map(det.xi, t)[0], truth, tol)
        sweep.append({"percentile": q, "threshold": t, "precision": p, "recall": r, "f": _f_score(p, r)})
    return {
        "pair": pair.name, "precision": precision, "recall": recall, "f": _f_score(precision, recall),
        "threshold": threshold, "tolerance_px": tol, "jump": jump,
        "depth_edge_share": float(truth.mean()), "xi_edge_share": float(edges.mean()),
        "found": bool(det.found), "ms": float(det.timings_ms.get("total", float("nan"))),
        "best_sweep": max(sweep, key=lambda row: row["f"]),
    }


def run_stereo_checks(pair: StereoPair | None = None, methods: Sequence[str] | None = None,
                      params: DetectionParams | None = None) -> dict:
    """Flow EPE of each backend and Ξ's edge precision/recall on a stereo pair (default: Middlebury motorcycle).

    Returns
    -------
    dict
        ``pair``, ``size`` ([H, W]), ``epe`` (rows of
        :func:`~gapflyt.flow.accuracy.stereo_epe`) and ``xi_edges``
        (:func:`xi_edge_scores`).
    """
    pair = pair if pair is not None else load_stereo_motorcycle()
    return {"pair": pair.name, "size": list(pair.left.shape[:2]), "epe": stereo_epe(pair, methods),
            "xi_edges": xi_edge_scores(pair, params)}
