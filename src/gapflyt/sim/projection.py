"""How a planar wall projects into a pinhole camera: homography and closed-form depth.

A wall is a plane, so wall coordinates ``(u, v)`` map to pixels by a
homography, and the inverse depth of the plane is affine in pixel
coordinates. The flat renderer, the relief renderer and the exact flow are
all built on these two facts.
"""

from __future__ import annotations

import numpy as np

from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, Pose
from gapflyt.sim.scene import Wall

__all__ = [
    "apply_homography",
    "depth_from_coefficients",
    "image_corners",
    "inverse_depth_at",
    "inverse_depth_coefficients",
    "pixel_grid",
    "wall_homography",
]


def wall_homography(wall: Wall, camera: PinholeCamera, pose: Pose) -> np.ndarray:
    """Homography from wall coordinates to image pixels.

    Parameters
    ----------
    wall : Wall
    camera : PinholeCamera
    pose : Pose

    Returns
    -------
    ndarray of float, shape (3, 3)
        Maps ``(u, v, 1)`` (metres on the wall) to homogeneous pixels ``(x, y, 1)``.
    """
    r_cw = pose.rotation.T
    m = np.column_stack([wall.u_axis, wall.v_axis, wall.center - pose.position])
    return camera.K @ r_cw @ m


def inverse_depth_coefficients(wall: Wall, camera: PinholeCamera, pose: Pose) -> np.ndarray:
    """Coefficients of the wall plane's inverse depth, affine in pixel coordinates.

    Parameters
    ----------
    wall : Wall
    camera : PinholeCamera
    pose : Pose

    Returns
    -------
    ndarray of float, shape (3,)
        ``(a, b, c)`` with ``1 / Z = a x + b y + c`` (1/metres) at pixel ``(x, y)``.

    Raises
    ------
    InvalidInputError
        If the camera lies on the wall plane.
    """
    r_cw = pose.rotation.T
    n_c = r_cw @ wall.normal
    d = float(n_c @ (r_cw @ (wall.center - pose.position)))
    if abs(d) < 1e-9:
        raise InvalidInputError("the camera lies on a wall plane; move it off the wall")
    return (n_c @ np.linalg.inv(camera.K)) / d


def inverse_depth_at(coef: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Inverse depth (1/metres), shape (N,), of the plane `coef` at pixels `xy` (N, 2)."""
    return xy[:, 0] * coef[0] + xy[:, 1] * coef[1] + coef[2]


def image_corners(camera: PinholeCamera, margin: float) -> np.ndarray:
    """Corners (4, 2) of the image rectangle grown by `margin` pixels, clockwise from top left."""
    lo_x, lo_y = -0.5 - margin, -0.5 - margin
    hi_x, hi_y = camera.width - 0.5 + margin, camera.height - 0.5 + margin
    return np.array([[lo_x, lo_y], [hi_x, lo_y], [hi_x, hi_y], [lo_x, hi_y]])


def apply_homography(h: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Points (N, 2) mapped by the homography `h` (3, 3), dehomogenised."""
    p = xy @ h[:, :2].T + h[:, 2]
    return p[:, :2] / p[:, 2:3]


def pixel_grid(camera: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
    """Pixel-centre coordinates as broadcastable float32 arrays ``xs`` (1, W) and ``ys`` (H, 1)."""
    return (np.arange(camera.width, dtype=np.float32)[None, :],
            np.arange(camera.height, dtype=np.float32)[:, None])


def depth_from_coefficients(coef, xs, ys) -> np.ndarray:
    """Depth (metres, float32) of the plane `coef` at pixel coordinates `xs`, `ys` (broadcast together)."""
    return 1.0 / (np.float32(coef[0]) * xs + np.float32(coef[1]) * ys + np.float32(coef[2]))
