"""Where the flow can be trusted: the aperture problem, through the reference's structure tensor.

Brightness constancy only fixes the component of the flow along the image
gradient. Where a texture is one-dimensional (stripes, wood grain, an edge),
the flow along the stripes is whatever the flow method interpolated into it,
and on a repetitive pattern it is often a wrong match. The local structure
tensor of the reference,

    T(x) = B_σ * (∇I ∇Iᵀ)   (B_σ: a box window of standard deviation σ),

has one large eigenvalue across such stripes and a small one along them.
Normalised and floored by a share ε of its typical trace,

    T̂ = 2 (T + ε I) / (tr T + 2ε),

it is the identity on an isotropic texture (and on a blank one, where
the flow is the method's smooth fill from the surroundings) and nearly twice
the projector n nᵀ on the gradient's direction n on a striped one. Used as the
metric of the least-squares inverse depth (:mod:`~gapflyt.perception.parallax`),
a flow vector then counts by its component along the gradient only, and where
the stripes run along the translation field a(x) (nᵀa ≈ 0) the frame carries
no depth there at all (its weight aᵀT̂a is small).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from gapflyt.perception.orderstats import sampled_median

#: Gaussian window of the structure tensor, as a share of the image diagonal
#: (about a DIS patch at the analysis size).
TENSOR_SIGMA_FRACTION = 0.008

#: Floor ε of the tensor, as a share of its median trace: below this gradient
#: energy a pixel counts as blank (isotropic), not as striped.
TENSOR_FLOOR_SHARE = 0.1

__all__ = ["TENSOR_SIGMA_FRACTION", "TENSOR_FLOOR_SHARE", "ApertureTensor", "aperture_tensor"]


@dataclass(frozen=True)
class ApertureTensor:
    """The normalised structure tensor T̂ of one image, per pixel (each float32, shape (H, W)).

    Attributes
    ----------
    xx, xy, yy : ndarray of float32, shape (H, W)
        Entries of T̂; xx + yy = 2.
    """

    xx: np.ndarray
    xy: np.ndarray
    yy: np.ndarray

    def quadratic(self, ax, ay) -> np.ndarray:
        """aᵀT̂a per pixel for the field (ax, ay) (arrays broadcastable to (H, W))."""
        return self.xx * ax * ax + 2.0 * self.xy * ax * ay + self.yy * ay * ay

    def bilinear(self, u, v, ax, ay) -> np.ndarray:
        """ṗᵀT̂a per pixel for the flow (u, v) and the field (ax, ay)."""
        return u * (self.xx * ax + self.xy * ay) + v * (self.xy * ax + self.yy * ay)

    def isotropy(self) -> np.ndarray:
        """The smaller eigenvalue of T̂, in [0, 1]: 1 for isotropic or blank, → 0 for stripes."""
        spread = np.sqrt((self.xx - self.yy) ** 2 + 4.0 * self.xy * self.xy)
        return np.clip(1.0 - 0.5 * spread, 0.0, 1.0).astype(np.float32)


def aperture_tensor(gray: np.ndarray, sigma_px: float, floor_share: float = TENSOR_FLOOR_SHARE) -> ApertureTensor:
    """T̂ of `gray` (see the module docstring).

    Parameters
    ----------
    gray : ndarray of uint8 or float, shape (H, W)
    sigma_px : float
        Standard deviation of the window (a box of width √12 σ), pixels (> 0).
    floor_share : float
        ε as a share of the median of tr T (> 0).

    Returns
    -------
    ApertureTensor
    """
    image = gray.astype(np.float32)
    gx = cv2.Sobel(image, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    gy = cv2.Sobel(image, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    # A box of the Gaussian's standard deviation (width √12 σ), all three
    # products in one pass: the window only sets the scale of the texture.
    width = max(3, 2 * int(round(np.sqrt(12.0) * max(float(sigma_px), 0.5) / 2.0)) + 1)
    products = cv2.merge([gx * gx, gx * gy, gy * gy])
    txx, txy, tyy = cv2.split(cv2.boxFilter(products, -1, (width, width)))
    eps = np.float32(max(floor_share * sampled_median(txx + tyy), 1e-6))
    norm = 2.0 / (txx + tyy + 2.0 * eps)
    return ApertureTensor((txx + eps) * norm, txy * norm, (tyy + eps) * norm)
