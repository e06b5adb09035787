"""Relative inverse depth from the flows of a translating camera.

With Ω ≈ 0 the flow at image point x (coordinates centred on the image) is

    ṗ(x) = ρ(x) · a(x),   a(x) = (x V_z − V_x, y V_z − V_y),   ρ = 1/Z,

so every flow vector points along the translation field a(x), radially from
the focus of expansion (FOE). The paper's active scan keeps V_z ≪ V_x, V_y,
where a(x) is constant and ρ ∝ |ṗ|: TS²P's stacked flow magnitude. A real
vehicle also drifts forwards (the authors' own frames do), and then |ṗ|
shrinks towards the FOE whatever the depth, so the inverse flow magnitude
shows a false "far" blob at the FOE. Estimating a(x) from the flow itself
(its direction V up to scale, by least squares on the epipolar constraint
ṗ × a(x) = 0) and dividing it out gives ρ for any translation; for a purely
lateral scan it is exactly the paper's flow magnitude.

The direction is fitted robustly (:func:`estimate_translation`: a
least-median start, then reweighted least squares), where the reference's
structure tensor (:mod:`gapflyt.perception.aperture`) says the flow's
direction is measured: on stripes a flow method's guess along them is often
a long wrong match. Each frame's ρ is divided by its baseline (V is only a
direction), so that frames of different baselines measure ρ in one unit
wherever their weights differ. A flow vector far off its epipolar line (such
a guess) is no depth measurement: it votes for the wall instead
(:func:`_epipolar_consistency`).

From the stacked inverse depth, :func:`depth_proxy_from_flow` gives an image
proportional to depth and :func:`xi_from_depth_proxy` its gradient magnitude
Ξ, large exactly on the contour of the gap.

References
----------
.. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
   "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
   For Quadrotor Flight", IEEE RA-L 2018, Sec. II "Gap Detection using
   TS²P" (the stack of flow magnitudes, its inverse and Ξ).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from gapflyt._shared.imaging import STATS_STRIDE, pixel_grid
from gapflyt.perception.aperture import ApertureTensor
from gapflyt.perception.orderstats import median_1d, percentile_1d, sampled_median

#: Share of its typical strength below which the translation field is too weak
#: (near a FOE) for the flow to measure depth.
RELIABLE_FIELD_SHARE = 0.25

#: Values of ``DetectionParams.parallax_model`` (see :func:`relative_inverse_depth`).
PARALLAX_MODELS = ("translation", "lateral")

__all__ = [
    "PARALLAX_MODELS", "TranslationEstimate", "estimate_translation", "photometric_residual", "photometric_weights",
    "inverse_depth_from_flows", "stacked_flow_magnitude", "mean_of_magnitudes", "relative_inverse_depth", "depth_proxy_from_flow",
    "xi_from_depth_proxy",
]


@dataclass(frozen=True)
class TranslationEstimate:
    """Direction of the camera's translation between two frames, from their flow.

    Attributes
    ----------
    direction : ndarray, shape (3,)
        (V_x, V_y, V_z) up to a positive scale, unit norm, in image coordinates
        centred on the image and divided by `scale_px` (so V_z is comparable
        to V_x, V_y for a focal length near the image diagonal).
    foe_xy : tuple of float or None
        Focus of expansion in pixel coordinates, or None when V_z ≈ 0.
    inlier_fraction : float
        Share of the sampled flow vectors consistent with a pure translation.
    scale_px : float
        Coordinate normalisation, pixels.
    """

    direction: np.ndarray
    foe_xy: tuple[float, float] | None
    inlier_fraction: float
    scale_px: float


def _centred_grid(h: int, w: int, scale: float):
    """Row (1, W) and column (H, 1) vectors of centred, normalised coordinates (broadcast)."""
    xs = (np.arange(w, dtype=np.float32)[None, :] - (w - 1) / 2.0) / scale
    ys = (np.arange(h, dtype=np.float32)[:, None] - (h - 1) / 2.0) / scale
    return xs, ys


@lru_cache(maxsize=8)
def _sampled_grid(h: int, w: int, step: int) -> tuple[np.ndarray, np.ndarray]:
    """Raveled (x, y) of :func:`_centred_grid` (scaled by the diagonal) at every `step`-th pixel (read-only, cached)."""
    xs, ys = _centred_grid(h, w, float(np.hypot(h, w)))
    xs, ys = np.broadcast_arrays(xs[:, ::step], ys[::step, :])
    xs, ys = xs.ravel(), ys.ravel()
    xs.flags.writeable = False
    ys.flags.writeable = False
    return xs, ys


#: Random pairs of flow constraints tried for the robust start of the translation fit,
#: and how many constraints each is scored on (a random subset: a median needs few).
TRANSLATION_HYPOTHESES = 50
TRANSLATION_SCORED_ROWS = 200


#: A residual above this many times the typical (median) one marks an outlier
#: of the translation model (the fit's reweighting, :func:`_epipolar_consistency`).
INLIER_SPREAD = 3.0


#: Median residual (sine of the angle between flow and field) under which a
#: least-squares or lateral direction is accepted without trying pairs: about 1°.
GOOD_DIRECTION_RESIDUAL = 0.02


def _middle(values: np.ndarray) -> np.ndarray:
    """The middle order statistic of `values` along axis 0 (the median, the upper one for even counts)."""
    k = len(values) // 2
    return np.partition(values, k, axis=0)[k]


def _null_direction(rows: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The unit V minimising Σ (w_i rows_i · V)²: the smallest eigenvector of the 3×3 normal matrix."""
    weighted = rows * weights[:, None]
    return np.linalg.eigh(weighted.T @ weighted)[1][:, 0]


def _least_median_direction(unit_rows: np.ndarray, trusted: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """The translation direction with the least median residual, among `starts` and pair solutions.

    Any two constraints ``row · V = 0`` fix V as their cross product. Least
    median of squares over a fixed set of random pairs (a seeded generator:
    the same flow gives the same answer) tolerates up to half of the
    vectors being wrong, which a least-squares start does not: on striped
    walls the flow along the stripes is often a wrong match tens of pixels
    long, and it would pull the fit to a false focus of expansion. Pairs are
    only tried when none of the `starts` (rows of unit directions) fits the
    median vector within :data:`GOOD_DIRECTION_RESIDUAL`.
    """
    rng = np.random.default_rng(len(unit_rows))
    pool = np.flatnonzero(trusted)
    scored = unit_rows[pool[rng.integers(len(pool), size=min(len(pool), TRANSLATION_SCORED_ROWS))]]
    medians = _middle(np.abs(scored @ starts.T))
    if medians.min() <= GOOD_DIRECTION_RESIDUAL:
        return starts[int(np.argmin(medians))]
    pairs = pool[rng.integers(len(pool), size=(TRANSLATION_HYPOTHESES, 2))]
    candidates = np.cross(unit_rows[pairs[:, 0]], unit_rows[pairs[:, 1]])
    lengths = np.linalg.norm(candidates, axis=1)
    keep = lengths > 1e-9
    candidates = np.vstack([candidates[keep] / lengths[keep, None], starts])
    medians = _middle(np.abs(scored @ candidates.T))
    return candidates[int(np.argmin(medians))]


def estimate_translation(flow: np.ndarray, samples: int = 1500, iterations: int = 3,
                         pixel_weights: np.ndarray | None = None) -> TranslationEstimate:
    """Fit the translation direction that best explains `flow` (Ω ≈ 0).

    Solves ṗ × a(x) = 0, i.e. ``[v, -u, u·y - v·x] · V = 0`` for every
    sampled pixel: a least-median start (:func:`_least_median_direction`,
    from the least-squares fit, the purely lateral scan along the median
    flow and, when neither fits, pairs of constraints), then
    least squares by the smallest right singular vector on the vectors that
    agree with it, reweighted `iterations` times (independently moving or
    badly matched pixels drop out).

    Parameters
    ----------
    flow : ndarray of float32, shape (H, W, 2)
        Pixels.
    samples : int
        Number of pixels sampled on a regular grid.
    iterations : int
        Reweighting rounds.
    pixel_weights : ndarray of float32, shape (H, W), optional
        Trust in each pixel's flow *direction*, in [0, 1] (e.g.
        :meth:`gapflyt.perception.aperture.ApertureTensor.isotropy`: on
        stripes only the flow across them is measured, its direction is
        not); uniform when omitted.
    """
    h, w = flow.shape[:2]
    scale = float(np.hypot(h, w))
    step = max(1, int(np.sqrt(h * w / samples)))
    xs, ys = _sampled_grid(h, w, step)
    u = flow[::step, ::step, 0].ravel() / scale
    v = flow[::step, ::step, 1].ravel() / scale
    mag = np.hypot(u, v)
    ok = mag > percentile_1d(mag, 10) * 0.5 + 1e-9
    if ok.sum() < 3:
        # No motion to read a direction from (a duplicated frame): report none.
        return TranslationEstimate(np.array([1.0, 0.0, 0.0]), None, 0.0, scale)
    # Each constraint normalised by its flow magnitude: the residual is then
    # the sine of the angle between flow and translation field.
    unit_rows = np.column_stack([v, -u, u * ys - v * xs])[ok] / mag[ok, None]
    prior = np.ones(len(unit_rows)) if pixel_weights is None else pixel_weights[::step, ::step].ravel()[ok]
    if prior.sum() < 10:
        prior = np.ones(len(unit_rows))
    # The fit starts where the texture fixes the flow's direction.
    trusted = prior >= 0.5 * prior.max()
    if trusted.sum() < 10:
        trusted[:] = True
    lateral = np.array([-_middle(u[ok]), -_middle(v[ok]), 0.0])
    lateral = lateral / (np.linalg.norm(lateral) or 1.0)
    least_squares = _null_direction(unit_rows, prior)
    direction = _least_median_direction(unit_rows, trusted, np.vstack([least_squares, lateral]))
    weights = prior
    for _ in range(iterations):
        resid = np.abs(unit_rows @ direction)
        cutoff = max(INLIER_SPREAD * _middle(resid[trusted]), 1e-3)
        weights = prior * (resid <= cutoff)
        if weights.sum() < 10:
            weights = prior
            break
        direction = _null_direction(unit_rows, weights)
    return _oriented_estimate(direction, xs[ok], ys[ok], u[ok], v[ok], (h, w), scale,
                              float(weights.sum() / prior.sum()))


def _oriented_estimate(direction, xs, ys, u, v, shape, scale, inlier_fraction) -> TranslationEstimate:
    """The estimate with V's sign chosen so that flow points along +ρ·a with ρ > 0, and its FOE."""
    h, w = shape
    ax = xs * direction[2] - direction[0]
    ay = ys * direction[2] - direction[1]
    if _middle(u * ax + v * ay) < 0:
        direction = -direction
    direction = direction / np.linalg.norm(direction)
    foe = None
    if abs(direction[2]) > 1e-6:
        fx = direction[0] / direction[2] * scale + (w - 1) / 2.0
        fy = direction[1] / direction[2] * scale + (h - 1) / 2.0
        if np.isfinite(fx) and np.isfinite(fy) and abs(fx) < 1e6 and abs(fy) < 1e6:
            foe = (float(fx), float(fy))
    return TranslationEstimate(direction, foe, inlier_fraction, scale)


def photometric_residual(reference: np.ndarray, frame: np.ndarray, flow: np.ndarray, window: int = 5) -> np.ndarray:
    """|I_ref(x) − I_frame(x + ṗ(x))|, box-filtered over `window` pixels: float32 (H, W), gray levels.

    Parameters
    ----------
    reference, frame : ndarray of uint8, shape (H, W)
    flow : ndarray of float32, shape (H, W, 2)
        Pixels.
    window : int
        Box filter size, pixels.
    """
    xs, ys = pixel_grid(*reference.shape)
    warped = cv2.remap(frame, xs + flow[..., 0], ys + flow[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return cv2.blur(cv2.absdiff(reference, warped).astype(np.float32), (window, window))


def photometric_weights(
    reference: np.ndarray, frame: np.ndarray, flow: np.ndarray, sigma: float = 12.0, window: int = 5
) -> np.ndarray:
    """Per-pixel confidence in `flow`: 1 where it maps `reference` onto `frame`, → 0 where not.

    The residual |I_ref(x) − I_frame(x + ṗ(x))|, box-filtered over `window`
    pixels, is turned into a Cauchy weight 1 / (1 + (r/σ)²). Pixels occluded
    in that frame and flow that failed (large displacements, no texture) get
    small weights.

    Parameters
    ----------
    reference, frame : ndarray of uint8, shape (H, W)
    flow : ndarray of float32, shape (H, W, 2)
    sigma : float
        Residual (gray levels) at which the weight is 1/2.
    window : int
        Box filter size, pixels.
    """
    resid = photometric_residual(reference, frame, flow, window)
    # 1 / (1 + (r/σ)²), in place on the filtered residual (the same float32 operations).
    np.divide(resid, sigma, out=resid)
    np.square(resid, out=resid)
    resid += 1.0
    return np.divide(1.0, resid, out=resid)


def inverse_depth_from_flows(
    flows: Sequence[np.ndarray],
    weights: Sequence[np.ndarray] | None = None,
    tensor: ApertureTensor | None = None,
    aperture_metric: bool = True,
) -> tuple[np.ndarray, np.ndarray, list[TranslationEstimate]]:
    """Stacked relative inverse depth ρ from flows of one reference to N frames.

    Per frame, with V_k a unit direction, b_k ρ = (ṗ_k · a_k) / |a_k|², where
    the frame's baseline b_k is the median of that ratio (the dominant
    wall's); the stack is ρ = Σ w_k ṗ_k·a_k / b_k / Σ w_k |a_k|², which
    weights each frame by the strength of its translation field at that
    pixel (small near a FOE) and by the confidence `w_k` in its flow there,
    and is proportional to the mean flow magnitude of the paper for lateral
    scans and unit weights. Where the weights differ between frames, frames
    of different baselines still measure ρ in one unit. (The frames count
    alike rather than by their baselines: over a long baseline a flow
    method smears a small far region into the wall's flow, measured on the
    shift suite's tuning seeds.)

    The translation direction of each frame is fitted where the reference's
    aperture `tensor` T̂ says the flow's direction is measured (its
    isotropy). With `aperture_metric`, the products are also taken in T̂'s
    metric, ρ = Σ w_k ṗ_kᵀT̂a_k / Σ w_k a_kᵀT̂a_k: on stripes only the flow
    across them counts (the component brightness constancy measures), and a
    frame whose translation runs along the stripes carries no depth there.

    Parameters
    ----------
    flows : sequence of ndarray of float32, shape (H, W, 2)
    weights : sequence of ndarray of float32, shape (H, W), optional
        Per-frame, per-pixel confidence in the flow (see
        :func:`photometric_weights`); uniform when omitted.
    tensor : ApertureTensor, optional
        :func:`gapflyt.perception.aperture.aperture_tensor` of the reference
        (uniform trust and the Euclidean metric when omitted); of a reduced
        copy of it, it only weights the translation fit (no metric).
    aperture_metric : bool
        Read ρ in the metric of `tensor` (else the Euclidean one).

    Returns
    -------
    inverse_depth : ndarray of float32, shape (H, W)
        ρ in flow pixels per unit of translation field; only ratios matter.
    reliability : ndarray of float32, shape (H, W)
        Σ w_k a_kᵀT̂a_k relative to its median: near 0 at a FOE, where the
        flow carries no depth information, and on stripes along the motion.
    translations : list of TranslationEstimate
    """
    h, w = flows[0].shape[:2]
    isotropy = None if tensor is None else _isotropy_at(tensor, (h, w))
    aperture_metric = aperture_metric and tensor is not None and tensor.xx.shape == (h, w)
    estimates = [estimate_translation(f, pixel_weights=isotropy) for f in flows]
    scale = estimates[0].scale_px
    xs, ys = _centred_grid(h, w, scale)
    num = np.zeros((h, w), np.float32)
    den = np.zeros((h, w), np.float32)
    field = np.zeros((h, w), np.float32)
    guessed = np.zeros((h, w), np.float32)  # the share of den whose flow is off the epipolar line
    if weights is None:
        weights = [None] * len(flows)
    for flow, est, wk in zip(flows, estimates, weights):
        along, strength, euclidean, baseline = _frame_terms(flow, est.direction, xs, ys, tensor if aperture_metric else None)
        # In the tensor's metric the guess along stripes does not count already.
        consistent = np.float32(1.0) if aperture_metric else _epipolar_consistency(
            flow, est.direction, xs, ys, along, euclidean, baseline)
        photometric = np.float32(1.0) if wk is None else wk
        trusted = photometric * consistent
        guessed += (photometric - trusted) * strength
        field += photometric * euclidean
        # The frame's own terms, weighted in place last (`strength` may be `euclidean`).
        num += np.multiply(along, trusted, out=along)
        den += np.multiply(strength, trusted, out=strength)
    # The typical strength is the field's alone: on a wall striped along the
    # motion, where the metric leaves little, ρ is then drawn to the prior.
    typical = sampled_median(field) or 1.0
    inverse_depth = _drawn_to_prior(num, den, typical, guessed)
    # ρ·|a| has units of pixels: bring ρ back to "flow pixels at a typical field".
    inverse_depth *= np.sqrt(typical / len(flows))
    return inverse_depth.astype(np.float32), (den / typical).astype(np.float32), estimates


def _frame_terms(flow: np.ndarray, direction: np.ndarray, xs: np.ndarray, ys: np.ndarray,
                 tensor: ApertureTensor | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.float32]:
    """One frame's (ṗ·a / b, |a|², |a|²_Euclidean) in the metric of `tensor` when given (float32 (H, W)),
    and its baseline b."""
    vx, vy, vz = direction.astype(np.float32)
    # a(x) separates: a row vector for x and a column vector for y.
    ax = xs * vz - vx
    ay = ys * vz - vy
    euclidean = ax * ax + ay * ay
    if tensor is None:
        along, strength = flow[..., 0] * ax + flow[..., 1] * ay, euclidean
    else:
        along, strength = tensor.bilinear(flow[..., 0], flow[..., 1], ax, ay), tensor.quadratic(ax, ay)
    # V is a unit direction, so ṗ·a/|a|² is ρ times the frame's baseline b:
    # divided by it, every frame measures ρ in one unit (else a pixel where
    # the long baselines have small weights, as at the border they leave the
    # view by or in a small far region whose flow they smear into the wall's,
    # reads as far or as near), and each counts alike.
    baseline = _baseline(flow, ax, ay)
    return along / baseline, strength, euclidean, baseline


#: Distance of a frame's flow from the translation field's admissible vectors
#: (ρ·a with ρ ≥ 0), in units of the wall's inverse depth, at which the flow's
#: trust as a depth measurement is halved (:func:`_epipolar_consistency`).
#: Chosen on the shift suite's tuning seeds (0.2 / 0.3 / 0.5 / 1.0: 120 / 120 /
#: 117 / 118 of 150 passed, 118 without the weight).
EPIPOLAR_TOLERANCE = 0.3


def _epipolar_consistency(flow: np.ndarray, direction: np.ndarray, xs: np.ndarray, ys: np.ndarray,
                          along: np.ndarray, euclidean: np.ndarray, baseline: np.float32) -> np.ndarray:
    """Per-pixel trust in one frame's flow as a depth measurement: 1 on the epipolar line, → 0 far from it.

    A rigid scene seen by a translating camera moves along a(x) only, by
    ρ·a with ρ ≥ 0. A flow vector far across that line, or pointing back
    along it, is no measurement of depth: the flow method guessed (along
    stripes, where brightness constancy fixes only the component across
    them, DIS returns matches tens of pixels long in any direction). Its
    projection on a would read as a far surface. The distance from the
    nearest admissible vector, divided by the frame's baseline and |a| (so
    that it is in units of the wall's inverse depth, the wall being 1), is
    turned into the weight 1 / (1 + (e / t)⁴): flat near the line, where the
    flow's noise lies, and falling fast beyond. The tolerance t is
    :data:`EPIPOLAR_TOLERANCE`, or :data:`INLIER_SPREAD` times the frame's
    median e where that is larger (a rotating camera, real lenses).
    Where every frame guesses, ρ is drawn to the scene's prior (the wall):
    see :func:`_drawn_to_prior`.

    Parameters
    ----------
    flow : ndarray of float32, shape (H, W, 2)
        Pixels.
    direction : ndarray, shape (3,)
        The frame's :attr:`TranslationEstimate.direction`.
    xs, ys : ndarray of float32, shapes (1, W) and (H, 1)
        Centred, normalised coordinates (:func:`_centred_grid`).
    along, euclidean, baseline
        The frame's ṗ·a / b, |a|² and b (:func:`_frame_terms`, Euclidean metric).

    Returns
    -------
    ndarray of float32, shape (H, W)
        In (0, 1].
    """
    vx, vy, vz = direction.astype(np.float32)
    across = (flow[..., 1] * (xs * vz - vx) - flow[..., 0] * (ys * vz - vy)) / baseline
    behind = np.minimum(along, 0.0)
    # Squared, in units of the wall's flow there (ρ_wall = 1 reads as |ṗ| = b·|a|):
    # (distance / |a|)² / (b |a|)² with the products divided by b already.
    error2 = (across * across + behind * behind) / (euclidean * euclidean + np.float32(1e-18))
    # A rotation of the camera (or a lens the model ignores) moves every pixel
    # off its line by a similar amount: a guess stands out from the frame's
    # own typical residual, as in the translation fit's reweighting.
    tolerance2 = np.float32(max(EPIPOLAR_TOLERANCE, INLIER_SPREAD * np.sqrt(sampled_median(error2))) ** 2)
    ratio2 = error2 / tolerance2
    return 1.0 / (1.0 + ratio2 * ratio2)


def _isotropy_at(tensor: ApertureTensor, shape: tuple[int, int]) -> np.ndarray:
    """The tensor's isotropy at `shape` (H, W): a tensor of a reduced copy is read at the nearest pixel."""
    isotropy = tensor.isotropy()
    if isotropy.shape != shape:
        isotropy = cv2.resize(isotropy, (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST)
    return isotropy


def _drawn_to_prior(num: np.ndarray, den: np.ndarray, typical: float,
                    guessed: np.ndarray | None = None) -> np.ndarray:
    """num / den, drawn towards the scene's median ratio where den is below a share of `typical`.

    Near a FOE the field vanishes and the flow says nothing about depth:
    shrink ρ there towards the scene's median instead of towards 0, which
    would read as "infinitely far" and fake an opening at the FOE. Where
    the field is strong enough (:data:`RELIABLE_FIELD_SHARE` of its typical
    strength) ρ is left exact. The weight `guessed` (that of the flows off
    the epipolar line, see :func:`_epipolar_consistency`) votes for the
    prior too: a guess of the flow method is no evidence of depth.
    """
    reliable = den >= RELIABLE_FIELD_SHARE * typical
    sub = (slice(None, None, STATS_STRIDE), slice(None, None, STATS_STRIDE))
    ratio = num[sub][reliable[sub]] / den[sub][reliable[sub]]
    prior = float(median_1d(ratio)) if ratio.size else 0.0
    prior_weight = np.maximum(RELIABLE_FIELD_SHARE * typical - den, 0.0)
    if guessed is not None:
        prior_weight = np.maximum(prior_weight, guessed)
    return (num + prior_weight * prior) / (den + prior_weight)


#: Pixel stride of the samples a frame's baseline is read from.
BASELINE_STRIDE = 4


def _baseline(flow: np.ndarray, ax: np.ndarray, ay: np.ndarray) -> np.float32:
    """The frame's typical ρ·(its baseline) along the unit-direction field (ax, ay): the median of ṗ·a/|a|².

    Taken where the field is at least a quarter of its typical strength (not
    at a FOE), on every :data:`BASELINE_STRIDE`-th pixel: one number per frame.
    """
    sub = (slice(None, None, BASELINE_STRIDE), slice(None, None, BASELINE_STRIDE))
    fx, fy = flow[sub][..., 0], flow[sub][..., 1]
    # The field separates (ax a row, ay a column): sample each, the products broadcast to the grid.
    axs = ax[:: 1 if ax.shape[0] == 1 else BASELINE_STRIDE, ::BASELINE_STRIDE]
    ays = ay[::BASELINE_STRIDE, :: 1 if ay.shape[1] == 1 else BASELINE_STRIDE]
    strength = axs * axs + ays * ays
    usable = strength >= RELIABLE_FIELD_SHARE * float(median_1d(strength.ravel()))
    if not usable.any():
        return np.float32(1.0)
    value = float(median_1d((fx * axs + fy * ays)[usable] / strength[usable]))
    return np.float32(value) if value > 1e-6 else np.float32(1.0)


def stacked_flow_magnitude(
    flows: Sequence[np.ndarray], weights: Sequence[np.ndarray] | None = None
) -> tuple[np.ndarray, list[float]]:
    """Mean flow magnitude over the scan frames (the "temporal stack").

    Parameters
    ----------
    flows : sequence of ndarray of float32, shape (H, W, 2)
        Flow from the reference frame to each scan frame, pixels.
    weights : sequence of ndarray of float32, shape (H, W), optional
        Per-pixel weight of each frame; the plain mean when omitted.

    Returns
    -------
    mean_magnitude : ndarray of float32, shape (H, W)
        Pixels, averaged over the frames.
    median_magnitudes : list of float
        Median flow magnitude of each frame, pixels (a motion check).
    """
    mags = [cv2.magnitude(f[..., 0], f[..., 1]) for f in flows]
    return mean_of_magnitudes(mags, weights), [sampled_median(m) for m in mags]


def mean_of_magnitudes(magnitudes: Sequence[np.ndarray], weights: Sequence[np.ndarray] | None = None) -> np.ndarray:
    """The temporal stack of per-frame flow magnitudes (float32 (H, W) each): their mean, float32 (H, W).

    Weighted per pixel by `weights` when given (see :func:`stacked_flow_magnitude`).
    """
    if weights is None:
        return np.mean(magnitudes, axis=0, dtype=np.float32)
    return (sum(w * m for w, m in zip(weights, magnitudes)) / np.maximum(sum(weights), 1e-6)).astype(np.float32)


def relative_inverse_depth(
    flows: Sequence[np.ndarray], weights: Sequence[np.ndarray] | None, model: str,
    tensor: ApertureTensor | None = None, aperture_metric: bool = True,
) -> np.ndarray:
    """Stacked relative inverse depth by the parallax `model`, float32 (H, W).

    ``"translation"``: :func:`inverse_depth_from_flows` (forward drift does not
    read as depth), its directions fitted with the aperture `tensor` when
    given, and in its metric with `aperture_metric`;
    ``"lateral"``: the paper's :func:`stacked_flow_magnitude` (a purely
    sideways scan).
    """
    if model == "translation":
        return inverse_depth_from_flows(flows, weights, tensor, aperture_metric)[0]
    return stacked_flow_magnitude(flows, weights)[0]


def depth_proxy_from_flow(mean_magnitude: np.ndarray, smoothing_px: float = 0.0) -> np.ndarray:
    """Inverse stacked flow magnitude, normalised so the dominant (near) wall is 1.

    Under the scan's pure translation, flow magnitude is ∝ 1/Z, so its inverse
    is ∝ Z. Normalising by the median keeps thresholds independent of the
    scan's baseline and the scene's scale.

    Parameters
    ----------
    mean_magnitude : ndarray of float32, shape (H, W)
        Stacked flow magnitude, pixels.
    smoothing_px : float
        Gaussian sigma applied before inversion, pixels (0 for none).

    Returns
    -------
    depth_proxy : ndarray of float32, shape (H, W)
    """
    mag = mean_magnitude.astype(np.float32)
    if smoothing_px > 0:
        mag = cv2.GaussianBlur(mag, (0, 0), smoothing_px)
    median = sampled_median(mag)
    # Floor at a small share of the median so that flow dropouts do not
    # become infinitely far points.
    floor = max(0.05 * median, 1e-3)
    proxy = median / np.maximum(mag, floor)
    return proxy.astype(np.float32)


def xi_from_depth_proxy(depth_proxy: np.ndarray) -> np.ndarray:
    """Ξ = |∇ depth_proxy| with Sobel derivatives, float32 (H, W), per pixel.

    References
    ----------
    .. [1] GapFlyt (RA-L 2018), Sec. II: Ξ = ∇·‖ṗ‖⁻¹ of the stacked flow.
    """
    gx = cv2.Sobel(depth_proxy, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    gy = cv2.Sobel(depth_proxy, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    return cv2.magnitude(gx, gy)
