"""Detection metrics exactly as the paper defines them (Sec. IV, after Table II).

For one trial with ground-truth opening G and detected opening O (masks):

* coverage λ_D = |G ∩ O| / |G|; the trial is a *detection* when λ_D ≥ 0.75,
* false negative λ_N = |G ∩ O′| / |G|,
* false positive λ_P = |G′ ∩ O| / |G| (note: normalised by |G|, not |O|),

and over trials DR is the share of detections, AFN and AFP the means of λ_N
and λ_P over the successful trials only.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from gapflyt._shared.validation import as_mask
from gapflyt.errors import InvalidInputError

__all__ = ["DETECTION_COVERAGE_THRESHOLD", "TrialScore", "score_detection", "DetectionStats", "aggregate"]

#: The paper's success criterion: at least 75 % of G must be inside O.
DETECTION_COVERAGE_THRESHOLD = 0.75


@dataclass(frozen=True)
class TrialScore:
    """Per-trial overlap figures; all fractions of |G| except `iou`."""

    coverage: float
    false_negative: float
    false_positive: float
    iou: float

    @property
    def detected(self) -> bool:
        return self.coverage >= DETECTION_COVERAGE_THRESHOLD


def score_detection(ground_truth, opening) -> TrialScore:
    """Compare a detected opening with the ground-truth opening.

    Parameters
    ----------
    ground_truth : array_like of bool, shape (H, W)
        G, the true opening. Must not be empty.
    opening : array_like of bool, shape (H, W)
        O, the detected opening (may be empty: a missed detection).

    Returns
    -------
    TrialScore
    """
    g = as_mask(ground_truth, "ground-truth mask")
    o = as_mask(opening, "opening mask", shape=g.shape)
    g_area = int(g.sum())
    if g_area == 0:
        raise InvalidInputError("the ground-truth mask is empty: the gap is not in view")
    inter = int(np.count_nonzero(g & o))
    union = int(np.count_nonzero(g | o))
    fp = int(np.count_nonzero(o & ~g))
    return TrialScore(
        coverage=inter / g_area,
        false_negative=(g_area - inter) / g_area,
        false_positive=fp / g_area,
        iou=inter / union if union else 0.0,
    )


@dataclass(frozen=True)
class DetectionStats:
    """DR, AFN, AFP (fractions) and mean IoU over `trials` trials."""

    trials: int
    detections: int
    dr: float
    afn: float
    afp: float
    mean_iou: float


def aggregate(scores: Iterable[TrialScore]) -> DetectionStats:
    """Paper's DR, AFN and AFP over trials; AFN/AFP are NaN when nothing was detected."""
    scores = list(scores)
    if not scores:
        raise InvalidInputError("no trials to aggregate")
    hits = [s for s in scores if s.detected]
    nan = float("nan")
    return DetectionStats(
        trials=len(scores),
        detections=len(hits),
        dr=len(hits) / len(scores),
        afn=float(np.mean([s.false_negative for s in hits])) if hits else nan,
        afp=float(np.mean([s.false_positive for s in hits])) if hits else nan,
        mean_iou=float(np.mean([s.iou for s in scores])),
    )
