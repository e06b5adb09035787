"""How far to trust an opening: its calibrated confidence.

The evidence for an opening (:class:`OpeningEvidence`) is what the detector
measured about it: how much farther it looks than its rim (depth contrast),
how far the camera moved in the image (the parallax grows with it, the flow
noise does not), how much texture the reference has for the flow to grip,
how large the opening is, and how many frames were stacked.
:func:`confidence_from_evidence` maps it to the probability that the opening
is right (it covers at least 75 % of the gap and puts little outside it), by
a logistic model fitted on benchmark trials whose truth is known
(:data:`CALIBRATION`, with its provenance, stored as package data in
:data:`CALIBRATION_FILE`): confidence c means the opening
was right about c of the time on those trials. The model is monotone in each
piece of evidence, and the mission's ``min_confidence`` is a probability.

:func:`fit_calibration` refits it from (evidence, right) pairs,
:func:`expected_calibration_error` measures how well confidences match
outcomes and :func:`calibration_error_spread` how much of that error a
finite sample shows by chance.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from gapflyt.errors import InvalidInputError

__all__ = ["OpeningEvidence", "CALIBRATION", "CALIBRATION_FILE", "EVIDENCE_FEATURES", "load_calibration",
           "confidence_from_evidence", "fit_calibration", "expected_calibration_error", "reliability_table",
           "calibration_error_spread"]

#: The model's inputs, in order: natural logarithms of the evidence, each
#: floored at a small positive value.
EVIDENCE_FEATURES = ("log_depth_contrast", "log_motion_px", "log_texture", "log_area_fraction", "log_n_frames",
                     "log_flow_quality", "log_n_openings")

# Floors of the logarithms: below these the evidence is as good as none.
_FLOORS = {"depth_contrast": 1e-3, "motion_px": 1e-2, "texture": 1e-2, "area_fraction": 1e-5, "n_frames": 1.0,
           "flow_quality": 1e-3, "n_openings": 1.0}

#: Where the fitted model lives: package data, written by
#: ``python benchmarks/calibrate_confidence.py`` (which refits it on the
#: tuning seeds whenever the detector changes) and read once at import.
CALIBRATION_FILE = "confidence_model.json"


def load_calibration(text: str | None = None) -> dict:
    """The stored model (:data:`CALIBRATION_FILE`), or the one in `text` (JSON), checked.

    Returns
    -------
    dict
        ``features`` (:data:`EVIDENCE_FEATURES`), ``weights`` (one per
        feature), ``intercept`` and ``provenance``: confidence =
        1 / (1 + exp(-(intercept + weights · features))).

    Raises
    ------
    InvalidInputError
        If the model's features are not :data:`EVIDENCE_FEATURES`, a weight
        is missing or not finite, or it has no provenance.
    """
    import json
    from importlib.resources import files

    if text is None:
        text = files(__package__).joinpath(CALIBRATION_FILE).read_text(encoding="utf-8")
    model = json.loads(text)
    weights = np.asarray(model.get("weights", []), dtype=np.float64)
    if model.get("features") != list(EVIDENCE_FEATURES) or weights.shape != (len(EVIDENCE_FEATURES),):
        raise InvalidInputError(f"confidence model: features must be {list(EVIDENCE_FEATURES)} with one weight "
                                f"each, got {model.get('features')} and {weights.size} weights")
    if not (np.all(np.isfinite(weights)) and np.isfinite(float(model.get("intercept", np.nan)))):
        raise InvalidInputError("confidence model: weights and intercept must be finite numbers")
    if not model.get("provenance"):
        raise InvalidInputError("confidence model: it has no provenance (what it was fitted on)")
    return model


@dataclass(frozen=True)
class OpeningEvidence:
    """What the detector measured about one opening.

    Attributes
    ----------
    depth_contrast : float
        Median depth proxy inside over that of its rim, minus one.
    motion_px : float
        Largest median flow magnitude among the stacked frames, pixels at
        the analysis size (short side ``analysis_short_side_px``): how far
        the camera moved, in a unit that does not depend on the input size.
    texture : float
        Laplacian standard deviation of the reference at the analysis size,
        gray levels.
    area_fraction : float
        The opening's share of the image.
    n_frames : int
        Scan frames in the stack.
    flow_quality : float
        Mean photometric weight of the stacked flows, in [0, 1]
        (:func:`gapflyt.perception.parallax.photometric_weights`): how well
        they map the reference onto each frame.
    n_openings : int
        Openings accepted in the scan (one gap, or several).
    """

    depth_contrast: float
    motion_px: float
    texture: float
    area_fraction: float
    n_frames: int
    flow_quality: float = 1.0
    n_openings: int = 1

    def features(self) -> np.ndarray:
        """The model's inputs (:data:`EVIDENCE_FEATURES`), float64 (7,)."""
        values = asdict(self)
        return np.array([np.log(max(float(values[k]), floor)) for k, floor in _FLOORS.items()])

    def summary(self) -> dict:
        """JSON-ready (rounded) evidence."""
        return {k: (round(float(v), 4) if isinstance(v, float) else v) for k, v in asdict(self).items()}


#: The fitted model (:func:`load_calibration`); refit it with
#: ``python benchmarks/calibrate_confidence.py`` whenever the detector changes.
CALIBRATION = load_calibration()


def _sigmoid(z):
    return 1.0 / (1.0 + np.exp(-np.clip(z, -50.0, 50.0)))


def confidence_from_evidence(evidence: OpeningEvidence, calibration: dict | None = None) -> float:
    """Probability in [0, 1] that the opening with this evidence is right.

    Parameters
    ----------
    evidence : OpeningEvidence
    calibration : dict, optional
        A model as :func:`fit_calibration` returns; default :data:`CALIBRATION`.
    """
    model = CALIBRATION if calibration is None else calibration
    z = float(model["intercept"]) + float(np.dot(model["weights"], evidence.features()))
    return float(_sigmoid(z))


def fit_calibration(evidence: Sequence[OpeningEvidence], right: Sequence[bool], *, sample_weight=None,
                    l2: float = 1e-2, iterations: int = 50) -> dict:
    """Fit the logistic model of :func:`confidence_from_evidence` by penalised maximum likelihood.

    Parameters
    ----------
    evidence : sequence of OpeningEvidence
        One per accepted opening of the calibration trials.
    right : sequence of bool
        Whether each opening was right against the ground truth.
    sample_weight : sequence of float, optional
        Weight of each pair (e.g. to give two benchmarks equal say); default 1.
    l2 : float
        Ridge penalty on the weights (not the intercept), per unit of weight.
    iterations : int
        Newton steps.

    Returns
    -------
    dict
        ``features``, ``weights``, ``intercept`` (add ``provenance`` before storing it).

    Raises
    ------
    InvalidInputError
        Fewer than 10 samples, lengths that differ, or only one outcome.
    """
    y = np.asarray(right, dtype=np.float64)
    if len(evidence) != len(y) or len(y) < 10:
        raise InvalidInputError(f"fit_calibration needs >= 10 (evidence, right) pairs, got {len(evidence)}/{len(y)}")
    if y.min() == y.max():
        raise InvalidInputError("fit_calibration needs both right and wrong openings")
    sw = np.ones(len(y)) if sample_weight is None else np.asarray(sample_weight, dtype=np.float64)
    if sw.shape != y.shape or np.any(sw < 0) or not np.all(np.isfinite(sw)):
        raise InvalidInputError("sample_weight must hold one finite weight >= 0 per pair")
    x = np.column_stack([np.ones(len(y)), np.array([e.features() for e in evidence])])
    beta = np.zeros(x.shape[1])
    penalty = l2 * sw.sum() * np.diag([0.0] + [1.0] * (x.shape[1] - 1))
    for _ in range(iterations):
        p = _sigmoid(x @ beta)
        gradient = x.T @ (sw * (p - y)) + penalty @ beta
        hessian = (x * (sw * p * (1.0 - p))[:, None]).T @ x + penalty + 1e-9 * np.eye(x.shape[1])
        step = np.linalg.solve(hessian, gradient)
        beta -= step
        if np.max(np.abs(step)) < 1e-8:
            break
    return {"features": list(EVIDENCE_FEATURES), "weights": [float(b) for b in beta[1:]],
            "intercept": float(beta[0])}


def reliability_table(confidence: Sequence[float], right: Sequence[bool], bins: int = 10) -> list[dict]:
    """Per confidence bin (equal widths on [0, 1]): count, mean confidence, share right."""
    c = np.asarray(confidence, dtype=np.float64)
    y = np.asarray(right, dtype=np.float64)
    index = np.minimum((c * bins).astype(int), bins - 1)
    table = []
    for b in range(bins):
        sel = index == b
        if sel.any():
            table.append({"lo": b / bins, "hi": (b + 1) / bins, "count": int(sel.sum()),
                          "mean_confidence": float(c[sel].mean()), "share_right": float(y[sel].mean())})
    return table


def expected_calibration_error(confidence: Sequence[float], right: Sequence[bool], bins: int = 10) -> float:
    """Count-weighted mean |share right − mean confidence| over the bins of :func:`reliability_table`."""
    table = reliability_table(confidence, right, bins)
    total = sum(row["count"] for row in table)
    if not total:
        raise InvalidInputError("expected_calibration_error needs at least one confidence")
    return float(sum(row["count"] * abs(row["share_right"] - row["mean_confidence"]) for row in table) / total)


def calibration_error_spread(confidence: Sequence[float], right: Sequence[bool], draws: int = 1000,
                             seed: int = 0, bins: int = 10) -> dict:
    """How far the :func:`expected_calibration_error` of a finite sample is from chance.

    The binned ECE of a few hundred openings is noisy and biased upwards: a
    perfectly calibrated model shows a clearly positive ECE on them.

    Parameters
    ----------
    confidence, right : sequences
        One per opening, as for :func:`expected_calibration_error`.
    draws : int
        Resamples for each interval (>= 10).
    seed : int
        Seed of the resampling.
    bins : int

    Returns
    -------
    dict
        ``ece`` (of the sample), ``bootstrap_ci95`` (percentile interval
        over resamples of the openings with replacement), and
        ``calibrated_mean``, ``calibrated_ci95``: the ECE that a perfectly
        calibrated model with these confidences shows on this many openings
        (outcomes drawn with probability = confidence), its noise floor.

    Raises
    ------
    InvalidInputError
        For no confidences, lengths that differ, or fewer than 10 draws.
    """
    c = np.asarray(confidence, dtype=np.float64)
    y = np.asarray(right, dtype=bool)
    if c.shape != y.shape or c.size == 0:
        raise InvalidInputError(f"calibration_error_spread needs one outcome per confidence (>= 1), got "
                                f"{c.size} and {y.size}")
    if draws < 10:
        raise InvalidInputError(f"draws must be >= 10, got {draws}")
    rng = np.random.default_rng(seed)
    resampled = []
    for _ in range(draws):
        pick = rng.integers(0, c.size, c.size)
        resampled.append(expected_calibration_error(c[pick], y[pick], bins))
    calibrated = [expected_calibration_error(c, rng.random(c.size) < c, bins) for _ in range(draws)]
    return {"ece": expected_calibration_error(c, y, bins), "openings": int(c.size),
            "bootstrap_ci95": [float(v) for v in np.percentile(resampled, [2.5, 97.5])],
            "calibrated_mean": float(np.mean(calibrated)),
            "calibrated_ci95": [float(v) for v in np.percentile(calibrated, [2.5, 97.5])]}
