"""Derotation: an image warped to another attitude of the same camera.

A pure rotation of the camera moves the image by the homography
``H = K R_ref^T R K^-1`` whatever the depths, so the attitude the IMU gives
removes the rotational part of the motion exactly. What is left is the
translation-only motion that TS²P and the tracker's FOE model assume.

References
----------
.. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
   "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
   For Quadrotor Flight", IEEE RA-L 2018, Sec. III-A (the scan assumes
   Ω ≈ 0) and Sec. III-C (tracking while the vehicle pitches).
"""

from __future__ import annotations

import cv2
import numpy as np

from gapflyt.geometry.camera import PinholeCamera, check_rotation

__all__ = ["derotation_homography", "derotate"]


def derotation_homography(camera: PinholeCamera, rotation, reference_rotation) -> np.ndarray:
    """Homography taking pixels of a camera with `rotation` to the same camera at `reference_rotation`.

    Parameters
    ----------
    camera : PinholeCamera
        Intrinsics ``K``.
    rotation, reference_rotation : array_like, shape (3, 3)
        Camera-to-world rotations of the frame and of the reference attitude.

    Returns
    -------
    ndarray, shape (3, 3)
        ``H = K R_ref^T R K^-1``.
    """
    r = check_rotation(rotation, "rotation")
    r_ref = check_rotation(reference_rotation, "reference_rotation")
    k = camera.K
    return k @ r_ref.T @ r @ np.linalg.inv(k)


def derotate(image: np.ndarray, camera: PinholeCamera, rotation, reference_rotation) -> tuple[np.ndarray, np.ndarray]:
    """`image` as the camera would have seen it at the attitude `reference_rotation`.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C)
        Frame taken by `camera` with the camera-to-world `rotation`.
    camera : PinholeCamera
    rotation, reference_rotation : array_like, shape (3, 3)
        Camera-to-world rotations of the frame and of the wanted attitude.

    Returns
    -------
    warped : ndarray, the shape and dtype of `image`
        Bilinear warp; pixels from outside the frame repeat its border.
    homography : ndarray, shape (3, 3)
        The :func:`derotation_homography` used (frame pixels to warped pixels).
    """
    h = derotation_homography(camera, rotation, reference_rotation)
    size = (camera.width, camera.height)
    return cv2.warpPerspective(image, h, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE), h
