"""Safe point of an opening: where the vehicle should aim to fly through.

GapFlyt (Sec. III-A) defines the *safest point* as the centre of the largest
ellipse with the vehicle's eccentricity (its projection Q) that fits inside
the opening O, with a penalty on the ellipse's tilt so that less aggressive
manoeuvres are preferred. Because that needs scale and is costly, the paper
flies with an approximation, the median of O. This module provides both:

* :func:`median_point` – coordinate-wise median of a mask (the paper's
  approximation as used by the tracker);
* :func:`geometric_median` – the L1 point ``argmin_x sum ||o - x||`` the paper
  writes, by Weiszfeld's iterations;
* :func:`largest_inscribed_ellipse` – the paper's own formulation, also for
  non-convex openings;
* :class:`SafePointFilter` – the Kalman filter that smooths the safe point
  over time (jumps happen when tracking resets or switches label set).

Coordinates are (x, y) pixels, x to the right, y down, pixel centres at
integer coordinates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

from gapflyt._shared.validation import as_mask
from gapflyt.errors import InvalidInputError
from gapflyt.vehicle.airframe import BEBOP2_TX2_AXIS_RATIO

__all__ = [
    "median_point",
    "geometric_median",
    "InscribedEllipse",
    "largest_inscribed_ellipse",
    "FilterUpdate",
    "SafePointFilter",
]

def _nonempty_mask(mask, name: str) -> np.ndarray:
    m = as_mask(mask, name)
    if not m.any():
        raise InvalidInputError(f"{name} is empty: it has no True pixel")
    return m


def median_point(mask) -> tuple[float, float]:
    """Coordinate-wise median of the True pixels of `mask`.

    Parameters
    ----------
    mask : array_like of bool, shape (H, W)

    Returns
    -------
    (x, y) : tuple of float
        Pixels.

    Raises
    ------
    InvalidInputError
        If `mask` is malformed or empty.
    """
    m = _nonempty_mask(mask, "mask")
    ys, xs = np.nonzero(m)
    return float(np.median(xs)), float(np.median(ys))


def geometric_median(
    points_or_mask, tol_px: float = 1e-3, max_iterations: int = 200
) -> tuple[float, float]:
    """Geometric (L1) median ``argmin_x sum_i ||p_i - x||_2`` by Weiszfeld's algorithm.

    Parameters
    ----------
    points_or_mask : array_like
        Either points, shape (N, 2) as (x, y) pixels (any numeric dtype), or a
        boolean mask, shape (H, W), whose True pixels are the points. Pass
        masks as ``bool``: a non-bool (N, 2) array is read as points.
    tol_px : float
        Stop when an iteration moves the estimate less than this, px.
    max_iterations : int

    Returns
    -------
    (x, y) : tuple of float

    Raises
    ------
    InvalidInputError
        For an empty set or malformed input.
    """
    arr = np.asarray(points_or_mask)
    if arr.dtype == bool:
        m = _nonempty_mask(arr, "mask")
        ys, xs = np.nonzero(m)
        pts = np.column_stack([xs, ys]).astype(np.float64)
    else:
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise InvalidInputError(
                f"points has shape {arr.shape}, expected (N, 2) points or a bool (H, W) mask"
            )
        pts = arr.astype(np.float64)
        if len(pts) == 0:
            raise InvalidInputError("points is empty: the geometric median needs at least one point")
        if not np.all(np.isfinite(pts)):
            raise InvalidInputError("points contains NaN or infinite coordinates")
    x = np.median(pts, axis=0)  # a good start, and exact for symmetric sets
    for _ in range(int(max_iterations)):
        d = np.hypot(*(pts - x).T)
        at = d < 1e-9
        w = 1.0 / np.where(at, 1.0, d)
        w[at] = 0.0
        if w.sum() == 0:
            break
        x_new = (pts * w[:, None]).sum(axis=0) / w.sum()
        if at.any():
            # Vardi–Zhang: an estimate on a data point stays there unless the
            # pull of the others exceeds the points sitting on it.
            pull = np.linalg.norm(((pts[~at] - x) * w[~at, None]).sum(axis=0))
            gamma = min(1.0, at.sum() / pull) if pull > 0 else 1.0
            x_new = (1 - gamma) * x_new + gamma * x
        step = float(np.hypot(*(x_new - x)))
        x = x_new
        if step < tol_px:
            break
    return float(x[0]), float(x[1])


@dataclass(frozen=True)
class InscribedEllipse:
    """Largest ellipse of a given eccentricity inside an opening.

    Attributes
    ----------
    center : (float, float)
        (x, y) pixels: the safe point.
    semi_axes : (float, float)
        (major, minor) semi-axes in pixels; ``minor = axis_ratio * major``.
    angle_deg : float
        Tilt of the major axis from the image x axis, degrees, positive from
        +x towards +y (clockwise as displayed, since y points down).
    scale : float
        The major semi-axis in pixels: the factor by which the unit-major
        ellipse of the vehicle's shape is scaled to fill the opening.
    score : float
        ``scale * (1 - tilt_penalty * |angle| / max_tilt_deg)``, the
        quantity maximised.
    """

    center: tuple[float, float]
    semi_axes: tuple[float, float]
    angle_deg: float
    scale: float
    score: float


def largest_inscribed_ellipse(
    opening,
    axis_ratio: float = BEBOP2_TX2_AXIS_RATIO,
    max_tilt_deg: float = 30.0,
    tilt_penalty: float = 0.1,
    tilt_step_deg: float = 2.5,
    max_side_px: int = 256,
) -> InscribedEllipse:
    """Centre of the largest vehicle-shaped ellipse that fits inside the opening.

    For each candidate tilt θ the mask is rotated by −θ and stretched by
    ``1 / axis_ratio`` across the major axis, which turns every ellipse of
    that tilt and eccentricity into a circle. The maximum of the Euclidean
    distance transform of the warped mask is then the radius of the largest
    inscribed circle, i.e. of the largest inscribed ellipse; this holds for
    non-convex openings as well. Among the tilts, the one with the largest
    ``size * (1 - tilt_penalty * |θ| / max_tilt_deg)`` wins. When several
    centres give the same size (an ellipse that can slide, e.g. in a long
    rectangle) the centroid of that plateau of the distance transform is
    returned, so symmetric openings give their centre of symmetry.

    Parameters
    ----------
    opening : array_like of bool, shape (H, W)
        The opening O. Pixels outside the image count as not open.
    axis_ratio : float
        Minor/major axis ratio of the vehicle's projection, in (0, 1]. The
        default is a Bebop 2 (12 cm / 38.2 cm,
        :data:`~gapflyt.vehicle.airframe.BEBOP2_TX2_AXIS_RATIO`).
    max_tilt_deg : float
        Largest tilt |θ| considered, degrees in [0, 90].
    tilt_penalty : float
        Relative size given up at the largest tilt: with 0.1 a tilt of
        `max_tilt_deg` must allow a 10 % larger ellipse to be chosen. >= 0.
    tilt_step_deg : float
        Spacing of the candidate tilts, degrees (> 0).
    max_side_px : int
        The mask is downscaled so that its larger side is at most this many
        pixels before the search (speed); results are in input pixels.

    Returns
    -------
    InscribedEllipse

    Raises
    ------
    InvalidInputError
        For an empty or malformed mask or parameters out of range.

    References
    ----------
    .. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
       "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
       For Quadrotor Flight", IEEE RA-L 2018, Sec. III-A (the safest point).
    """
    m = _nonempty_mask(opening, "opening")
    _check_ellipse_options(axis_ratio, max_tilt_deg, tilt_penalty, tilt_step_deg, max_side_px)
    r = float(axis_ratio)
    crop, (x0, y0) = _crop_with_closed_margin(m)
    h, w = crop.shape
    g = min(1.0, max_side_px / max(h, w))

    best = None
    for theta in _candidate_tilts(max_tilt_deg, tilt_step_deg):
        found = _inscribed_circle_at_tilt(crop, theta, g, r)
        if found is None:
            continue
        a, dist, affine = found
        score = a * (1.0 - tilt_penalty * abs(theta) / max_tilt_deg) if max_tilt_deg > 0 else a
        if best is None or score > best[0] + 1e-9:
            best = (score, theta, a, dist, affine)
    if best is None:  # pragma: no cover - a non-empty mask always survives θ = 0
        raise InvalidInputError("opening is too thin to hold any ellipse")
    score, theta, a, dist, affine = best
    ox, oy = _plateau_centre(dist, affine)
    return InscribedEllipse(
        center=(float(ox + x0), float(oy + y0)), semi_axes=(float(a), float(a * r)),
        angle_deg=float(theta), scale=float(a), score=float(score),
    )


def _check_ellipse_options(axis_ratio, max_tilt_deg, tilt_penalty, tilt_step_deg, max_side_px) -> None:
    if not (0.0 < float(axis_ratio) <= 1.0):
        raise InvalidInputError(f"axis_ratio must lie in (0, 1] (minor / major), got {axis_ratio}")
    if not (0.0 <= float(max_tilt_deg) <= 90.0):
        raise InvalidInputError(f"max_tilt_deg must lie in [0, 90], got {max_tilt_deg}")
    if not tilt_step_deg > 0:
        raise InvalidInputError(f"tilt_step_deg must be > 0, got {tilt_step_deg}")
    if not tilt_penalty >= 0:
        raise InvalidInputError(f"tilt_penalty must be >= 0, got {tilt_penalty}")
    if int(max_side_px) < 16:
        raise InvalidInputError(f"max_side_px must be >= 16, got {max_side_px}")


def _crop_with_closed_margin(mask: np.ndarray) -> tuple[np.ndarray, tuple[int, int]]:
    """The mask's bounding box with a margin of 2 closed pixels, float32 (h, w), and its (x0, y0)."""
    ys, xs = np.nonzero(mask)
    y0, x0 = ys.min() - 2, xs.min() - 2
    crop = np.zeros((ys.max() - y0 + 3, xs.max() - x0 + 3), np.float32)
    crop[ys - y0, xs - x0] = 1.0
    return crop, (x0, y0)


def _candidate_tilts(max_tilt_deg: float, tilt_step_deg: float) -> list[float]:
    """0, then ±step, ±2 step, ... up to ±max_tilt_deg (which is always included), degrees."""
    n_half = int(math.floor(max_tilt_deg / tilt_step_deg + 1e-9))
    tilts = [0.0] + [s * k * tilt_step_deg for k in range(1, n_half + 1) for s in (1, -1)]
    if max_tilt_deg > 0 and n_half * tilt_step_deg < max_tilt_deg - 1e-9:
        tilts += [max_tilt_deg, -max_tilt_deg]
    return tilts


def _inscribed_circle_at_tilt(crop: np.ndarray, theta: float, g: float, r: float):
    """Largest ellipse of tilt `theta` (degrees) in `crop`, as a circle of the warped mask.

    The crop is scaled by `g` and warped by ``diag(1, 1/r) R(-theta)``, which
    makes every such ellipse a circle. Returns ``(a, dist, affine)``: the
    major semi-axis in crop pixels, the distance transform of the warped
    mask (float32) and the 2x3 affine that warped it; None when the warped
    mask is empty.
    """
    h, w = crop.shape
    corners = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1]], np.float64)
    t = math.radians(theta)
    c, s = math.cos(t), math.sin(t)
    rot_inv = np.array([[c, s], [-s, c]])  # R(-θ)
    lin = np.diag([g, g / r]) @ rot_inv
    warped_corners = corners @ lin.T
    lo = warped_corners.min(axis=0) - 2.0
    hi = warped_corners.max(axis=0) + 2.0
    size = np.ceil(hi - lo).astype(int) + 1
    affine = np.hstack([lin, -lo[:, None]])
    warped = cv2.warpAffine(
        crop, affine, (int(size[0]), int(size[1])), flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT, borderValue=0.0,
    )
    binary = (warped >= 0.5).astype(np.uint8)
    if not binary.any():
        return None
    dist = cv2.distanceTransform(binary, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    rho = float(dist.max())
    # Inscribed-circle radius: distance to the nearest closed pixel centre
    # minus half a pixel.
    return max(rho - 0.5, 0.0) / g, dist, affine


def _plateau_centre(dist: np.ndarray, affine: np.ndarray) -> tuple[float, float]:
    """Centroid of the distance transform's top plateau, mapped back to crop pixels (x, y).

    An ellipse that can slide (a long rectangle) has a plateau of maxima; its
    centroid is the centre of symmetry of symmetric openings. A bent plateau
    whose centroid is off it gives the first maximum instead.
    """
    rho = float(dist.max())
    plateau = (dist >= rho - 0.5).astype(np.uint8)
    iy, ix = np.unravel_index(int(np.argmax(dist)), dist.shape)
    _, labels = cv2.connectedComponents(plateau, connectivity=8)
    comp = labels == labels[iy, ix]
    py, px = np.nonzero(comp)
    cx, cy = float(px.mean()), float(py.mean())
    if not comp[int(round(cy)), int(round(cx))]:
        cx, cy = float(ix), float(iy)
    inv = cv2.invertAffineTransform(affine)
    ox, oy = inv @ np.array([cx, cy, 1.0])
    return ox, oy


@dataclass(frozen=True)
class FilterUpdate:
    """Result of one :meth:`SafePointFilter.update`.

    Attributes
    ----------
    position : (float, float) or None
        Filtered safe point (x, y), px; None before the first measurement.
    velocity : (float, float) or None
        Filtered velocity (vx, vy), px/s.
    accepted : bool
        The measurement was used.
    rejected : bool
        A measurement was given but gated out as an outlier (a jump).
    predicted_only : bool
        No measurement was used (missing or rejected): prediction only.
    reinitialised : bool
        The filter restarted at the measurement, because it was the first one
        or because `max_rejections` consecutive measurements disagreed with
        the prediction (a persistent jump, e.g. a switch of label set).
    mahalanobis : float
        Normalised innovation distance of the measurement (NaN if none).
    """

    position: tuple[float, float] | None
    velocity: tuple[float, float] | None
    accepted: bool
    rejected: bool
    predicted_only: bool
    reinitialised: bool
    mahalanobis: float


class SafePointFilter:
    """Constant-velocity Kalman filter for the safe point, with outlier gating.

    State ``(x, y, vx, vy)`` in px and px/s, measurement ``(x, y)``; built on
    :class:`filterpy.kalman.KalmanFilter`.

    Parameters
    ----------
    measurement_std_px : float
        Standard deviation of a safe-point measurement, px.
    acceleration_std_px_s2 : float
        Standard deviation of the white-noise acceleration, px/s².
    initial_velocity_std_px_s : float
        Prior standard deviation of the velocity at (re)initialisation, px/s.
    gate_sigma : float
        Measurements farther than this many standard deviations (Mahalanobis
        distance of the innovation) from the prediction are rejected.
    max_rejections : int
        After this many consecutive rejections the jump is taken to be real
        and the filter restarts at the measurement.

    Attributes
    ----------
    kf : filterpy.kalman.KalmanFilter
        The underlying filter (``kf.x`` is the state, ``kf.P`` its covariance).
    initialised : bool
    consecutive_rejections : int
    """

    def __init__(
        self,
        measurement_std_px: float = 2.0,
        acceleration_std_px_s2: float = 300.0,
        initial_velocity_std_px_s: float = 100.0,
        gate_sigma: float = 4.0,
        max_rejections: int = 3,
    ) -> None:
        for name, v in (
            ("measurement_std_px", measurement_std_px),
            ("acceleration_std_px_s2", acceleration_std_px_s2),
            ("initial_velocity_std_px_s", initial_velocity_std_px_s),
            ("gate_sigma", gate_sigma),
        ):
            if not (np.isfinite(v) and v > 0):
                raise InvalidInputError(f"{name} must be a positive number, got {v}")
        if int(max_rejections) < 1:
            raise InvalidInputError(f"max_rejections must be >= 1, got {max_rejections}")
        self.measurement_std_px = float(measurement_std_px)
        self.acceleration_std_px_s2 = float(acceleration_std_px_s2)
        self.initial_velocity_std_px_s = float(initial_velocity_std_px_s)
        self.gate_sigma = float(gate_sigma)
        self.max_rejections = int(max_rejections)
        self.kf = KalmanFilter(dim_x=4, dim_z=2)
        self.kf.H = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
        self.kf.R = np.eye(2) * self.measurement_std_px**2
        self.initialised = False
        self.consecutive_rejections = 0
        self._model_dt = None

    @property
    def position(self) -> tuple[float, float] | None:
        """Current filtered (x, y), px, or None before the first measurement."""
        if not self.initialised:
            return None
        return float(self.kf.x[0, 0]), float(self.kf.x[1, 0])

    @property
    def velocity(self) -> tuple[float, float] | None:
        """Current filtered (vx, vy), px/s, or None before the first measurement."""
        if not self.initialised:
            return None
        return float(self.kf.x[2, 0]), float(self.kf.x[3, 0])

    def reset(self, measurement=None) -> None:
        """Forget the track; with a measurement, restart there at zero velocity."""
        self.initialised = False
        self.consecutive_rejections = 0
        if measurement is not None:
            self._start(self._as_measurement(measurement))

    def _start(self, z: np.ndarray, velocity=None) -> None:
        v = np.zeros(2) if velocity is None else np.asarray(velocity, float)
        self.kf.x = np.array([[z[0]], [z[1]], [v[0]], [v[1]]], dtype=float)
        self.kf.P = np.diag(
            [self.measurement_std_px**2] * 2 + [self.initial_velocity_std_px_s**2] * 2
        ).astype(float)
        self.initialised = True
        self.consecutive_rejections = 0

    @staticmethod
    def _as_measurement(measurement) -> np.ndarray:
        z = np.asarray(measurement, dtype=float).ravel()
        if z.shape != (2,) or not np.all(np.isfinite(z)):
            raise InvalidInputError(
                f"measurement must be two finite numbers (x, y) in px or None, got {measurement!r}"
            )
        return z

    def update(self, measurement, dt: float) -> FilterUpdate:
        """Advance the filter by `dt` and fuse a measurement if there is one.

        Parameters
        ----------
        measurement : (x, y) or None
            Raw safe point in px, or None when there is no measurement this
            frame (then the filter only predicts).
        dt : float
            Time since the previous update, seconds (> 0).

        Returns
        -------
        FilterUpdate
        """
        if not (np.isfinite(dt) and dt > 0):
            raise InvalidInputError(f"dt must be a positive number of seconds, got {dt}")
        z = None if measurement is None else self._as_measurement(measurement)
        if not self.initialised:
            if z is None:
                return FilterUpdate(None, None, False, False, True, False, float("nan"))
            self._start(z)
            return FilterUpdate(self.position, self.velocity, True, False, False, True, 0.0)

        if dt != self._model_dt:  # frames usually come at a fixed rate: reuse F and Q
            self.kf.F = np.array(
                [[1, 0, dt, 0], [0, 1, 0, dt], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float
            )
            self.kf.Q = Q_discrete_white_noise(
                dim=2, dt=dt, var=self.acceleration_std_px_s2**2, block_size=2, order_by_dim=False
            )
            self._model_dt = dt
        self.kf.predict()
        if z is None:
            return FilterUpdate(self.position, self.velocity, False, False, True, False, float("nan"))

        # H selects the position, so H x and H P H^T are slices; the 2x2
        # innovation covariance is inverted in closed form.
        ix = z[0] - self.kf.x[0, 0]
        iy = z[1] - self.kf.x[1, 0]
        p = self.kf.P
        r = self.kf.R
        sxx, sxy, syy = p[0, 0] + r[0, 0], p[0, 1] + r[0, 1], p[1, 1] + r[1, 1]
        det = sxx * syy - sxy * sxy
        d = math.sqrt(max(0.0, (syy * ix * ix - 2.0 * sxy * ix * iy + sxx * iy * iy) / det))
        if d > self.gate_sigma:
            self.consecutive_rejections += 1
            if self.consecutive_rejections >= self.max_rejections:
                self._start(z, velocity=self.velocity)
                return FilterUpdate(self.position, self.velocity, True, False, False, True, d)
            return FilterUpdate(self.position, self.velocity, False, True, True, False, d)
        self.consecutive_rejections = 0
        self.kf.update(z)
        return FilterUpdate(self.position, self.velocity, True, False, False, False, d)
