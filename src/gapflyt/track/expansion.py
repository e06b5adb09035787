"""Focus-of-expansion (FOE) motion model of GapFlyt's label-set propagation.

Algorithm 1 of the paper models the image motion of a (roughly planar, fronto-
parallel) set of points between frames ``i`` and ``j`` as an expansion about
the focus of expansion ``(x0, y0)``::

    x_j - x_i = alpha * (x_i - x0)
    y_j - y_i = alpha * (y_i - y0)

``alpha`` is the divergence (inverse time to contact in frames). Written with
``beta = alpha * x0`` (and ``beta_y = alpha * y0``) the model is linear in the
unknowns, ``[x_i, -1] [alpha, beta]^T = x_j - x_i``, which the paper solves
with a pseudo-inverse, then ``x0 = beta / alpha``.

Translation
    The model is a similarity without rotation: ``p_j = (1 + alpha) p_i - b``
    with ``b = (beta, beta_y)``, i.e. a scaling by ``1 + alpha`` about the FOE.
    The pair ``(beta, beta_y)`` is the (negated) translation term, so lateral
    drift is part of the model: a camera that translates sideways while it
    approaches moves the FOE, it does not break the fit. For a pure
    translation ``alpha -> 0`` and the FOE goes to infinity, but ``alpha`` and
    ``b`` stay well defined, which is why the fit and the propagation use
    ``(alpha, beta, beta_y)`` and never divide by ``alpha``.

Line 5 of Algorithm 1
    The paper writes ``y0 = < C_y^j (1/alpha) (C_y^j - C_y^i) >``, which is not
    dimensionally consistent with its own model. Solving the y-equation of the
    model for ``y0`` gives ``y0 = y_i - (y_j - y_i) / alpha``; its least-squares
    version for a given ``alpha`` is ``beta_y = mean(alpha * y_i - (y_j - y_i))``
    and ``y0 = beta_y / alpha``. That is what ``alpha_from="x"`` computes. The
    default ``alpha_from="xy"`` estimates ``alpha`` from both coordinates (the
    same isotropic model, twice the equations), which halves its variance.

Robustness
    KLT tracks contain outliers (occlusion boundaries, repeated texture,
    points of the other depth layer). The fit is LMedS: two-point hypotheses
    (a pair of points determines the three unknowns), the one with the least
    median residual wins, its robust scale sets an inlier threshold, and the
    model is re-estimated by least squares on the inliers (twice).

References
----------
.. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
   "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
   For Quadrotor Flight", IEEE RA-L 2018, Sec. III-B, Algorithm 1 (label
   set propagation).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from gapflyt._shared.validation import as_mask
from gapflyt.errors import InvalidInputError

__all__ = [
    "FitStatus",
    "ExpansionFit",
    "fit_expansion",
    "propagate_points",
    "propagate_mask",
    "expansion_matrix",
]

_NAN = float("nan")


class FitStatus(str, enum.Enum):
    """Outcome of :func:`fit_expansion`; the value says it in words."""

    OK = "ok"
    TOO_FEW_POINTS = "too few points to fit the expansion"
    SMALL_SPREAD = "points too close together to separate expansion from translation"
    NO_MOTION = "no motion between the frames"
    NO_EXPANSION = "no significant expansion: focus of expansion at infinity"


@dataclass(frozen=True)
class ExpansionFit:
    """Result of :func:`fit_expansion`.

    The model maps a point ``p_i`` of frame ``i`` to ``p_j = (1 + alpha) p_i - (beta, beta_y)``.

    Attributes
    ----------
    alpha : float
        Divergence per frame (dimensionless); > 0 when approaching. NaN when
        the model could not be determined.
    beta, beta_y : float
        ``alpha * x0`` and ``alpha * y0`` in pixels (the negated translation).
    foe_x, foe_y : float
        Focus of expansion in pixels; NaN when ``alpha`` is not significant.
    n_points : int
        Number of point pairs given.
    n_inliers : int
        Number of pairs consistent with the model (used in the final fit).
    residual_px : float
        RMS of the 2-D residual over the inliers, in pixels.
    alpha_std : float
        Standard error of ``alpha`` from the least-squares fit.
    degenerate : bool
        True when the result must not be trusted as an expansion (see `status`).
    reason : str
        Empty when not degenerate, otherwise an explanation with numbers.
    status : FitStatus
        Machine-readable form of `reason`.
    inliers : ndarray of bool, shape (n_points,)
        Which pairs were used in the final fit.
    """

    alpha: float
    beta: float
    foe_x: float
    foe_y: float
    n_points: int
    residual_px: float
    degenerate: bool
    reason: str
    beta_y: float = float("nan")
    n_inliers: int = 0
    alpha_std: float = float("nan")
    status: FitStatus = FitStatus.OK
    inliers: np.ndarray = field(default_factory=lambda: np.zeros(0, bool), repr=False)

    @property
    def scale(self) -> float:
        """Image scale change ``1 + alpha`` between the frames."""
        return 1.0 + self.alpha

    @property
    def translation_px(self) -> tuple[float, float]:
        """Translation ``(tx, ty)`` of the similarity ``p_j = scale * p_i + t``, in pixels."""
        return (-self.beta, -self.beta_y)

    @property
    def usable(self) -> bool:
        """True when the parameters are determined, so the model can propagate points.

        This holds for a proper expansion and also for the degenerate but
        well-determined cases NO_MOTION (identity) and NO_EXPANSION (translation).
        """
        return math.isfinite(self.alpha) and math.isfinite(self.beta) and math.isfinite(self.beta_y)

    @property
    def matrix(self) -> np.ndarray:
        """The model as a 2x3 forward affine matrix (for ``cv2.warpAffine``)."""
        return expansion_matrix(self.alpha, self.beta, self.beta_y)


def expansion_matrix(alpha: float, beta: float, beta_y: float) -> np.ndarray:
    """2x3 affine matrix of ``p -> (1 + alpha) p - (beta, beta_y)``."""
    s = 1.0 + alpha
    return np.array([[s, 0.0, -beta], [0.0, s, -beta_y]], dtype=np.float64)


def _as_points(points, name: str) -> np.ndarray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim == 3 and arr.shape[1] == 1:  # OpenCV's (N, 1, 2)
        arr = arr[:, 0, :]
    if arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InvalidInputError(f"{name} has shape {arr.shape}, expected (N, 2) pixel coordinates (x, y)")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} contains NaN or infinite coordinates")
    return arr


def _as_complex(points: np.ndarray) -> np.ndarray:
    """(N, 2) float64 points as N complex numbers ``x + iy`` (a view where possible).

    The model ``d = alpha z - b`` has a real ``alpha`` and a complex ``b``, so
    in complex form every step is half as many array operations as with
    separate x and y arrays; on arrays this small NumPy's per-call overhead,
    not the arithmetic, sets the cost (the fit runs twice per tracked frame).
    """
    return np.ascontiguousarray(points, dtype=np.float64).view(np.complex128).ravel()


def _least_squares(z: np.ndarray, e: np.ndarray, alpha_from: str) -> tuple[float, complex, float]:
    """Pseudo-inverse solution of the stacked model equations, in closed form.

    For ``alpha_from="xy"`` the system is ``[[x_i, -1, 0], [y_i, 0, -1]] [alpha,
    beta, beta_y]^T = [dx_i, dy_i]`` over all points; eliminating the offsets
    gives ``alpha = sum(c . r) / sum(c . c)`` with ``c``, ``r`` the centred points
    and displacements. For ``"x"`` only the x rows determine ``alpha``.

    Parameters
    ----------
    z, e : ndarray of complex, shape (N,)
        Points and displacements as ``x + iy``.

    Returns
    -------
    alpha : float
    b : complex
        ``beta + i beta_y``, so that the model displacement is ``alpha z - b``.
    sxx : float
        ``sum |c|^2`` over the coordinates used (N times the squared RMS spread).
    """
    n = len(z)
    mean_z = z.sum() / n  # sum() / n: ndarray.mean() costs 3x more on arrays this small
    mean_e = e.sum() / n
    c = z - mean_z
    r = e - mean_e
    if alpha_from == "x":
        sxx = float(np.dot(c.real, c.real))
        num = float(np.dot(c.real, r.real))
    else:
        sxx = float(np.vdot(c, c).real)
        num = float(np.vdot(c, r).real)
    alpha = num / sxx if sxx > 0 else 0.0
    return alpha, alpha * mean_z - mean_e, sxx


def _abs2(v: np.ndarray) -> np.ndarray:
    return v.real * v.real + v.imag * v.imag


def fit_expansion(
    points0,
    points1,
    *,
    alpha_from: str = "xy",
    robust: bool = True,
    n_hypotheses: int = 24,
    min_points: int = 3,
    min_inlier_px: float = 0.3,
    min_spread_px: float = 1.0,
    min_motion_px: float = 0.05,
    alpha_significance: float = 3.0,
    rng: np.random.Generator | int | None = 0,
) -> ExpansionFit:
    """Fit the FOE expansion model to point correspondences.

    Parameters
    ----------
    points0, points1 : array_like, shape (N, 2) or (N, 1, 2)
        The same N points in frame i and frame j, as (x, y) pixels.
    alpha_from : {"xy", "x"}
        Estimate ``alpha`` from both coordinates (default) or, as Algorithm 1
        does, from the x coordinates only (then ``beta_y`` is the least-squares
        y-offset for that ``alpha``).
    robust : bool
        Use LMedS hypotheses and inlier re-fitting (default). False gives the
        plain least-squares (pseudo-inverse) solution on all points.
    n_hypotheses : int
        Number of random point pairs tried by LMedS.
    min_points : int
        Fewer pairs than this give status TOO_FEW_POINTS.
    min_inlier_px : float
        Floor of the inlier threshold on the 2-D residual, in pixels.
    min_spread_px : float
        RMS distance of the points from their centroid below which expansion
        and translation cannot be told apart (SMALL_SPREAD), in pixels.
    min_motion_px : float
        RMS model displacement below which the frames are taken as not moving
        (NO_MOTION), in pixels.
    alpha_significance : float
        ``|alpha|`` must exceed this many standard errors, otherwise the status
        is NO_EXPANSION (FOE at infinity; the model is then a translation).
    rng : numpy Generator, int or None
        Randomness for LMedS; the default seed makes the fit reproducible.

    Returns
    -------
    ExpansionFit
        Never raises for degenerate data: `degenerate`, `status` and `reason`
        say what is wrong. For TOO_FEW_POINTS and SMALL_SPREAD the parameters
        are NaN; NO_MOTION and NO_EXPANSION keep finite parameters (the model
        is then an identity or a translation) but NaN FOE.

    Raises
    ------
    InvalidInputError
        If the arrays are not (N, 2), differ in length, or hold NaN/inf.
    """
    p0, p1 = _check_pairs(points0, points1, alpha_from)
    n = len(p0)
    if n < max(min_points, 2):
        return _failed(n, FitStatus.TOO_FEW_POINTS, f"too few points: {n} < {max(min_points, 2)}")
    z = _as_complex(p0)
    e = _as_complex(p1 - p0)
    # Least squares on all pairs, which also measures their spread.
    alpha, b, sxx = _least_squares(z, e, alpha_from)
    if math.sqrt(sxx / n) < min_spread_px:
        return _small_spread(n, sxx, n, min_spread_px, "points")
    if robust and n >= 4:
        inliers = _lmeds_inliers(z, e, n_hypotheses, min_points, min_inlier_px, alpha_from, rng)
    else:
        inliers = np.ones(n, bool)
    return _fit_inliers(
        z, e, inliers, (alpha, b, sxx), alpha_from=alpha_from, min_points=min_points,
        min_spread_px=min_spread_px, min_motion_px=min_motion_px,
        alpha_significance=alpha_significance,
    )


def _fit_inliers(z, e, inliers, fit_all, *, alpha_from, min_points, min_spread_px, min_motion_px,
                 alpha_significance) -> ExpansionFit:
    """Least squares on the inliers of `z`, `e` (complex (n,)), then its statistics and status.

    `fit_all` is the least-squares solution ``(alpha, b, sxx)`` on all pairs,
    reused when every pair is an inlier; the other options are those of
    :func:`fit_expansion`.
    """
    n = len(z)
    m = int(np.count_nonzero(inliers))
    if m < max(min_points, 2):
        return _failed(
            n, FitStatus.TOO_FEW_POINTS,
            f"too few points agree on one expansion: {m} inliers of {n}", inliers=inliers,
        )
    zin, ein = (z, e) if m == n else (z[inliers], e[inliers])
    alpha, b, sxx = fit_all if m == n else _least_squares(zin, ein, alpha_from)
    if math.sqrt(sxx / m) < min_spread_px:
        return _small_spread(n, sxx, m, min_spread_px, "inliers", inliers)
    return _classified_fit(zin, ein, alpha, b, sxx, n, inliers, min_motion_px, alpha_significance)


def _check_pairs(points0, points1, alpha_from: str) -> tuple[np.ndarray, np.ndarray]:
    """The two point sets as float64 (N, 2) arrays of equal length; `alpha_from` checked."""
    p0 = _as_points(points0, "points0")
    p1 = _as_points(points1, "points1")
    if p0.shape != p1.shape:
        raise InvalidInputError(
            f"points0 and points1 must hold the same number of points, got {len(p0)} and {len(p1)}"
        )
    if alpha_from not in ("xy", "x"):
        raise InvalidInputError(f'alpha_from must be "xy" or "x", got {alpha_from!r}')
    return p0, p1


def _failed(n: int, status: FitStatus, reason: str, inliers=None, residual: float = _NAN) -> ExpansionFit:
    """A fit whose parameters could not be determined (all NaN)."""
    return ExpansionFit(
        alpha=_NAN, beta=_NAN, foe_x=_NAN, foe_y=_NAN, n_points=n, residual_px=residual,
        degenerate=True, reason=reason, beta_y=_NAN, n_inliers=0, status=status,
        inliers=np.zeros(n, bool) if inliers is None else inliers,
    )


def _small_spread(n, sxx, count, min_spread_px, what, inliers=None) -> ExpansionFit:
    """The SMALL_SPREAD failure for `count` `what` ("points", "inliers") with spread sum `sxx`."""
    spread = math.sqrt(sxx / count)
    return _failed(
        n, FitStatus.SMALL_SPREAD,
        f"{what} too close together: RMS spread {spread:.3g} px < {min_spread_px:g} px",
        inliers=inliers,
    )


def _classified_fit(zin, ein, alpha, b, sxx, n, inliers, min_motion_px, alpha_significance) -> ExpansionFit:
    """The fit on the inliers `zin`, `ein` with its statistics and status (OK, NO_MOTION, NO_EXPANSION).

    Parameters
    ----------
    zin, ein : ndarray of complex, shape (m,)
        Inlier points and displacements as ``x + iy``, px.
    alpha, b, sxx : float, complex, float
        Their least-squares solution (see :func:`_least_squares`).
    n : int
        Number of pairs given (inliers and outliers).
    inliers : ndarray of bool, shape (n,)
    min_motion_px, alpha_significance : float
        As for :func:`fit_expansion`.
    """
    m = len(zin)
    model = alpha * zin - b  # model displacement, complex (m,)
    res = ein - model
    ss_res = float(np.vdot(res, res).real)
    residual = math.sqrt(ss_res / m)
    sigma_axis = math.sqrt(ss_res / max(2 * m - 3, 1))
    # Var(alpha) = sigma^2 / sum |p - mean p|^2 (over the coordinates used).
    alpha_std = sigma_axis / math.sqrt(sxx) if sxx > 0 else float("inf")
    motion = math.sqrt(float(np.vdot(model, model).real) / m)
    beta, beta_y = float(b.real), float(b.imag)
    common = dict(
        alpha=alpha, beta=beta, beta_y=beta_y, n_points=n, residual_px=residual,
        n_inliers=m, alpha_std=float(alpha_std), inliers=inliers,
    )
    if motion < min_motion_px:
        return ExpansionFit(
            foe_x=_NAN, foe_y=_NAN, degenerate=True, status=FitStatus.NO_MOTION,
            reason=f"no motion: RMS displacement {motion:.3g} px < {min_motion_px:g} px", **common,
        )
    if not abs(alpha) > alpha_significance * alpha_std or alpha == 0.0:
        return ExpansionFit(
            foe_x=_NAN, foe_y=_NAN, degenerate=True, status=FitStatus.NO_EXPANSION,
            reason=(
                f"no significant expansion: |alpha| = {abs(alpha):.3g} <= "
                f"{alpha_significance:g} x {alpha_std:.3g} (its standard error); the points "
                f"translate by {motion:.3g} px RMS, the FOE is at infinity"
            ),
            **common,
        )
    return ExpansionFit(
        foe_x=beta / alpha, foe_y=beta_y / alpha, degenerate=False, reason="",
        status=FitStatus.OK, **common,
    )


def _lmeds_inliers(z, e, n_hypotheses, min_points, min_inlier_px, alpha_from, rng) -> np.ndarray:
    """Inlier mask from LMedS over two-point hypotheses, refined by least squares.

    `z` and `e` are the points and displacements as complex numbers (see
    :func:`_as_complex`).
    """
    n = len(z)
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    # random() scaled and truncated: a third of the cost of integers() here.
    i, k = (gen.random((2, n_hypotheses)) * n).astype(np.intp)
    zi, zk, ei, ek = z[i], z[k], e[i], e[k]
    dz, de = zi - zk, ei - ek
    if alpha_from == "x":
        num, den = dz.real * de.real, dz.real * dz.real
    else:
        num, den = (dz.conj() * de).real, _abs2(dz)
    # Pairs of (nearly) coincident points give a wild alpha; they lose the
    # median contest below, so they need no special case.
    a = num / np.maximum(den, 1e-9)
    b = 0.5 * (a * (zi + zk) - (ei + ek))
    # Score the hypotheses on an evenly strided subsample of <= 48 points: the
    # median of 48 residuals ranks them well and keeps the cost flat in N.
    step = max(1, n // 48)
    r = np.abs((e[::step] + b[:, None]) - a[:, None] * z[::step])  # (H, S)
    kth = r.shape[1] // 2
    med = np.partition(r, kth, axis=1)[:, kth]
    best = int(np.argmin(med))
    # Robust per-axis sigma from the median 2-D residual (the Rayleigh median
    # is 1.1774 sigma), with the LMedS small-sample correction.
    sigma = (1.0 + 5.0 / max(r.shape[1] - 3, 1)) * float(med[best]) / 1.1774
    threshold2 = max(min_inlier_px, 3.03 * sigma) ** 2  # chi2(2) at 99 %
    inliers = _abs2(e - (a[best] * z - b[best])) <= threshold2
    if np.count_nonzero(inliers) >= max(min_points, 2):
        # One least-squares refinement: re-select with the fitted model's RMS.
        alpha, b_ls, _ = _least_squares(z[inliers], e[inliers], alpha_from)
        r2_all = _abs2(e - (alpha * z - b_ls))
        r2_in = r2_all[inliers]
        sigma2 = float(r2_in.sum()) / (2.0 * len(r2_in))
        inliers = r2_all <= max(min_inlier_px**2, 3.03**2 * sigma2)
    return inliers


def _require_usable(fit: ExpansionFit) -> None:
    if not isinstance(fit, ExpansionFit):
        raise InvalidInputError(f"fit must be an ExpansionFit, got {type(fit).__name__}")
    if not fit.usable:
        raise InvalidInputError(f"cannot propagate with a degenerate fit: {fit.reason}")


def propagate_points(points, fit: ExpansionFit) -> np.ndarray:
    """Move points from frame i to frame j with the fitted model.

    Parameters
    ----------
    points : array_like, shape (N, 2)
        (x, y) pixels in frame i.
    fit : ExpansionFit
        A fit whose parameters are determined (``fit.usable``); NO_MOTION and
        NO_EXPANSION fits are accepted (identity / translation).

    Returns
    -------
    ndarray of float64, shape (N, 2)

    Raises
    ------
    InvalidInputError
        If the fit has undetermined (NaN) parameters or `points` is malformed.
    """
    _require_usable(fit)
    p = _as_points(points, "points")
    return p * fit.scale - np.array([fit.beta, fit.beta_y])


def propagate_mask(mask, fit: ExpansionFit) -> np.ndarray:
    """Warp a label mask from frame i to frame j with the fitted model.

    Parameters
    ----------
    mask : array_like of bool, shape (H, W)
    fit : ExpansionFit
        A usable fit (see :func:`propagate_points`).

    Returns
    -------
    ndarray of bool, shape (H, W)
        The mask in frame j; what moves in from outside the image is False.

    Notes
    -----
    One ``cv2.warpAffine`` with nearest-neighbour sampling. When masks are
    propagated over many frames, warp the original mask with the composed
    model instead of warping the previous result, so that rounding does not
    accumulate.
    """
    _require_usable(fit)
    m = as_mask(mask, "mask")
    return warp_mask(m, fit.matrix)


def warp_mask(mask: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """Warp a bool mask with a forward 2x3 affine matrix (nearest neighbour)."""
    h, w = mask.shape
    out = cv2.warpAffine(
        mask.view(np.uint8), np.asarray(matrix, np.float64), (w, h),
        flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0,
    )
    return out.astype(bool)
