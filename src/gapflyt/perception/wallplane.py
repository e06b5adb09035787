"""The wall is a plane: flow vectors that no rigid scene behind it can produce are replaced by the wall's own.

A dense flow method fails on some walls in a way that no later stage can
undo: on stripes (wood, planks, blinds) only the flow across them is fixed by
the image, and on a repetitive pattern a long scan step aliases to the next
period. DIS then returns vectors tens of pixels long in any direction over
whole bands of the wall, which read as far (a false "gap runs out of the
image") or as near.

Geometry gives what the image does not. The wall seen around a gap is one
plane, so its image motion between the reference and a scan frame is one
homography H, which the correct vectors on the wall (its texture's corners,
seams, grain) fix: a robust fit (USAC) to the dense flow finds it even
where a third of the vectors are wrong. Behind the wall, a rigid scene seen
by the same translating camera moves along the wall's flow h(x) = H(x) − x,
by a share of it: the parallax of a farther surface is s·h(x) with
0 ≤ s ≤ 1 (s = Z_wall / Z_far for a sideways scan; near the FOE of a forward
drift, close to that). A flow vector that is far off that line, or longer
than the wall's own, is therefore not the far side's motion: it is the flow
method's guess, and the wall's flow replaces it, unless the vector explains
the image clearly better than the wall's (:data:`RESIDUAL_MARGIN_GRAY`: a
rotating camera, an object nearer than the wall). Where the vector is
admissible it is kept, unless the texture is one-dimensional
(:meth:`~gapflyt.perception.aperture.ApertureTensor.isotropy` below
:data:`MIN_ISOTROPY`) and the wall's flow explains the image at least as
well: on stripes the photometric residual cannot tell a slide along them
from the true motion, and the wall, the dominant plane, is the prior.

Where there is no gap the result is the wall's flow nearly everywhere, which
reads as one depth; where the far side is textured its vectors are
admissible and stay. Flows given by the user (e.g. another method's files)
are taken as they are.

References
----------
.. [1] M. Irani, P. Anandan, "A unified approach to moving object detection
   in 2D and 3D scenes", IEEE TPAMI 20(6), 1998 (plane + parallax: the
   residual motion after aligning a dominant plane lies along the epipolar
   field).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from gapflyt._shared.imaging import pixel_grid
from gapflyt.perception.aperture import TENSOR_SIGMA_FRACTION, aperture_tensor
from gapflyt.perception.parallax import EPIPOLAR_TOLERANCE, photometric_residual

__all__ = [
    "ADMISSIBLE_SLACK_PX", "MAX_PARALLAX_SHARE", "MIN_GUESSED_SHARE", "MIN_ISOTROPY", "RANSAC_THRESHOLD_FRACTION",
    "RESIDUAL_MARGIN_GRAY",
    "fit_wall_homography", "guessed_share", "homography_flow", "wall_consistent_flow", "wall_consistent_flows",
]

#: Flow vectors the homography is fitted to, and the guesses counted on (a regular grid over the image).
#: 1500 and 3000 gave 133 and 132 of the shift suite's 150 tuning trials; 1500 costs half.
FIT_SAMPLES = 1500

#: The robust fit's reprojection threshold (OpenCV's USAC_FAST: RANSAC with local optimisation), as a share
#: of the image diagonal (about 2 px at 384×576), no less than 1 px.
RANSAC_THRESHOLD_FRACTION = 0.003

#: Longest admissible parallax, as a share of the wall's flow: a far surface moves less than the wall
#: (s <= 1); the margin takes the flow's noise and a wall that is not quite one plane.
MAX_PARALLAX_SHARE = 1.3

#: A vector pointing back along the wall's flow by more than this share of it is not a far surface either.
MIN_PARALLAX_SHARE = -0.1

#: Flow noise, pixels, allowed across the wall's flow line besides EPIPOLAR_TOLERANCE of its length.
ADMISSIBLE_SLACK_PX = 1.0

#: Isotropy of the reference's texture below which it is one-dimensional (stripes): there the
#: photometric residual cannot tell the true motion from a slide along the stripes.
MIN_ISOTROPY = 0.7

#: A frame with fewer inadmissible sampled vectors than this share is left as it is: so few are the far
#: side and the flow's noise, not a failure of the flow method. A rotating camera moves the far side off
#: the wall's flow lines, and where the parallax is small the images cannot tell it from the wall: on the
#: real scene B as JPEG (quality 90) correcting its nearest frame (6 % inadmissible) put 1700 px outside the
#: window. Shift tuning seeds 0-149: 132 (1 %), 131 (8 %), 130 (10 %), 129 (20 %) of 150.
MIN_GUESSED_SHARE = 0.08

#: Box window of the photometric residuals compared, pixels.
RESIDUAL_WINDOW_PX = 7

#: How much better (gray levels of the box-filtered absolute residual, about a camera's noise) an
#: inadmissible vector must explain the image than the wall's flow to be kept. Tuning seeds 0-149:
#: 133 (no margin), 132 (2 and 4); the real scene B's window: IoU 0.12, 0.85 and 0.82.
RESIDUAL_MARGIN_GRAY = 2.0


def _sample_grid(shape: tuple[int, int], samples: int) -> tuple[np.ndarray, np.ndarray]:
    """(rows, columns) of a regular grid of about `samples` pixels over an image of `shape` (H, W)."""
    h, w = shape
    step = max(1, int(np.sqrt(h * w / samples)))
    ys, xs = np.mgrid[step // 2:h:step, step // 2:w:step]
    return ys.ravel(), xs.ravel()


def fit_wall_homography(flow: np.ndarray, samples: int = FIT_SAMPLES) -> np.ndarray | None:
    """The homography of the image's dominant plane from a dense `flow`, robustly (USAC); None when none fits.

    Parameters
    ----------
    flow : ndarray of float32, shape (H, W, 2)
        Pixels, from the reference to a scan frame.
    samples : int
        Number of vectors on a regular grid the fit sees.

    Returns
    -------
    ndarray of float64, shape (3, 3) or None
        Maps reference pixels (x, y, 1) to the frame's.
    """
    h, w = flow.shape[:2]
    ys, xs = _sample_grid((h, w), samples)
    src = np.column_stack([xs, ys]).astype(np.float32)
    dst = src + flow[ys, xs]
    if len(src) < 8 or not np.all(np.isfinite(dst)):
        return None
    threshold = max(1.0, RANSAC_THRESHOLD_FRACTION * float(np.hypot(h, w)))
    cv2.setRNGSeed(0)  # the robust fit draws random samples: seeded, the same flow gives the same wall
    homography, _ = cv2.findHomography(src, dst, cv2.USAC_FAST, ransacReprojThreshold=threshold, maxIters=2000,
                                       confidence=0.999)
    if homography is None or not np.all(np.isfinite(homography)):
        return None
    return homography


def guessed_share(flow: np.ndarray, homography: np.ndarray, samples: int = FIT_SAMPLES) -> float:
    """Share of the sampled vectors of `flow` that no rigid scene behind the plane of `homography` can produce."""
    ys, xs = _sample_grid(flow.shape[:2], samples)
    wall = _flow_at(homography, xs.astype(np.float64), ys.astype(np.float64))
    return float(1.0 - _admissible(flow[ys, xs], wall).mean())


def homography_flow(homography: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """The flow H(x) − x of `homography` at every pixel of an image of `shape` (H, W): float32 (H, W, 2)."""
    xs, ys = pixel_grid(*shape)
    return _flow_at(homography, xs, ys)


def _flow_at(homography: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """H(x) − x at the points (`xs`, `ys`), computed in their precision: float32 (..., 2)."""
    m = homography.astype(xs.dtype)
    den = m[2, 0] * xs + m[2, 1] * ys + m[2, 2]
    den = np.where(np.abs(den) < 1e-6, xs.dtype.type(1e-6), den)
    fx = (m[0, 0] * xs + m[0, 1] * ys + m[0, 2]) / den - xs
    fy = (m[1, 0] * xs + m[1, 1] * ys + m[1, 2]) / den - ys
    return np.stack([fx, fy], axis=-1).astype(np.float32)


def _admissible(flow: np.ndarray, wall: np.ndarray) -> np.ndarray:
    """Bool (H, W): `flow` is s·`wall` (MIN_PARALLAX_SHARE <= s <= MAX_PARALLAX_SHARE) up to the allowed noise."""
    hx, hy = wall[..., 0], wall[..., 1]
    dx, dy = flow[..., 0], flow[..., 1]
    length2 = hx * hx + hy * hy + np.float32(1e-6)
    share = (dx * hx + dy * hy) / length2
    length = np.sqrt(length2)
    across = np.abs(dx * hy - dy * hx) / length
    return ((across <= EPIPOLAR_TOLERANCE * length + ADMISSIBLE_SLACK_PX)
            & (share <= MAX_PARALLAX_SHARE) & (share >= MIN_PARALLAX_SHARE))


def wall_consistent_flow(reference: np.ndarray, frame: np.ndarray, flow: np.ndarray,
                         isotropy: np.ndarray) -> np.ndarray:
    """`flow` with the vectors no rigid scene behind the wall plane can produce replaced by the wall's flow.

    Parameters
    ----------
    reference, frame : ndarray of uint8, shape (H, W)
        Gray frames the flow was computed on.
    flow : ndarray of float32, shape (H, W, 2)
        Pixels, from `reference` to `frame`.
    isotropy : ndarray of float32, shape (H, W)
        The reference's texture isotropy (:meth:`ApertureTensor.isotropy`).

    Returns
    -------
    ndarray of float32, shape (H, W, 2)
        `flow` itself when no wall homography fits.
    """
    homography = fit_wall_homography(flow)
    if homography is None:
        return flow
    return _corrected(reference, frame, flow, homography, isotropy)


def _corrected(reference: np.ndarray, frame: np.ndarray, flow: np.ndarray, homography: np.ndarray,
               isotropy: np.ndarray) -> np.ndarray:
    """:func:`wall_consistent_flow` with the wall's `homography` given."""
    wall = homography_flow(homography, flow.shape[:2])
    admissible = _admissible(flow, wall)
    dense_error = photometric_residual(reference, frame, flow, RESIDUAL_WINDOW_PX)
    wall_error = photometric_residual(reference, frame, wall, RESIDUAL_WINDOW_PX)
    # An inadmissible vector that explains the image clearly better than the wall's is kept: a
    # rotating camera moves the far side off the wall's flow lines (the real scene B lost its
    # window without this), and an object nearer than the wall moves more than it.
    keep = admissible | (wall_error > dense_error + RESIDUAL_MARGIN_GRAY)
    # On stripes an admissible vector is a slide along them as often as the motion: the wall decides ties.
    keep &= ~(admissible & (isotropy < MIN_ISOTROPY) & (wall_error <= dense_error))
    return np.where(keep[..., None], flow, wall).astype(np.float32)


def wall_consistent_flows(reference: np.ndarray, frames: Sequence[np.ndarray],
                          flows: Sequence[np.ndarray]) -> list[np.ndarray]:
    """:func:`wall_consistent_flow` of each scan frame's flow whose wall plane the flow method missed.

    A frame where fewer than :data:`MIN_GUESSED_SHARE` of the sampled
    vectors are inadmissible (:func:`guessed_share`) is taken as it is: its
    flow follows the wall, and the correction would only trade the far
    side's noise for the wall's. The reference's texture isotropy is
    measured once, when a frame needs it.
    """
    isotropy = None
    out = []
    for frame, flow in zip(frames, flows):
        homography = fit_wall_homography(flow)
        if homography is None or guessed_share(flow, homography) < MIN_GUESSED_SHARE:
            out.append(flow)
            continue
        if isotropy is None:
            diagonal = float(np.hypot(*reference.shape[:2]))
            isotropy = aperture_tensor(reference, TENSOR_SIGMA_FRACTION * diagonal).isotropy()
        out.append(_corrected(reference, frame, flow, homography, isotropy))
    return out
